// The request contract: parsing, defaults, quality levels, series, round trip, refusals with
// their field paths, the presets, `vgl validate` / `vgl presets`, and docs/request.md.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>
#include <string>

#include <unistd.h>

#include "support/run_command.hpp"
#include "vgl/lab/json_text.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/request.hpp"

using nlohmann::json;
using namespace vgl::lab;
using vgl::test::run_command;

namespace {

const std::filesystem::path kSource = VGL_SOURCE_DIR;

// A full example request, every group given, as a user writes one.
const char* const kIssueExample = R"({
  "name": "CU 200 kPa, loose",
  "quality": "balanced",
  "specimen": {"shape": "cylinder", "diameter_m": 0.05, "height_m": 0.10,
               "particles": 5000, "radius_min_m": 0.0012, "radius_max_m": 0.0018,
               "porosity": 0.42, "seed": 1},
  "material": {"density_kg_m3": 2650, "contact_modulus_pa": 5e7, "stiffness_ratio": 0.5,
               "friction": 0.5, "rolling_friction": 0.0, "local_damping": 0.7,
               "bond_normal_strength_n": 0, "bond_shear_strength_n": 0},
  "fluid": {"bulk_modulus_pa": 2.2e9, "viscosity_pa_s": 1e-3, "kozeny_carman_factor": 1.0},
  "test": {"drainage": "undrained", "confining_pressure_pa": 200e3, "back_pressure_pa": 0,
           "b_check": {"increment_pa": 10e3},
           "loading": {"type": "monotonic", "axial_strain_rate_per_s": 0.5, "max_axial_strain": 0.15}},
  "output": {"record_every_axial_strain": 0.001, "snapshot_axial_strains": [0, 0.05, 0.10, 0.15]}
})";

ParsedRequest parse(const std::string& text) { return parse_request(json::parse(text)); }

TestRequest parse_one(const std::string& text) {
  const auto parsed = parse(text);
  INFO(to_json(parsed.errors).dump(1));
  REQUIRE(parsed.ok());
  REQUIRE(parsed.tests.size() == 1);
  return parsed.tests.front();
}

std::string paths_of(const std::vector<ValidationError>& errors) {
  std::string out;
  for (const auto& e : errors) out += e.path + ": " + e.message + "\n";
  return out;
}

const ValidationError* find_path(const std::vector<ValidationError>& errors, const std::string& path) {
  for (const auto& e : errors)
    if (e.path == path) return &e;
  return nullptr;
}

double uniform_radius_solid_volume(const SpecimenSpec& s) {
  const double a = s.radius_min_m, b = s.radius_max_m;
  return s.particles * 4.0 / 3.0 * std::numbers::pi * (b * b * b * b - a * a * a * a) / (4 * (b - a));
}

// A scratch file that removes itself.
struct TempFile {
  std::filesystem::path path;
  explicit TempFile(const std::string& name, const std::string& text)
      : path(std::filesystem::temp_directory_path() / ("vgl-test-request-" + std::to_string(::getpid()) + "-" + name)) {
    std::ofstream(path) << text;
  }
  ~TempFile() { std::filesystem::remove_all(path); }
};

std::string read_text(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TEST_CASE("a full example request parses as written", "[request]") {
  const auto parsed = parse(kIssueExample);
  INFO(paths_of(parsed.errors));
  REQUIRE(parsed.ok());
  REQUIRE(parsed.tests.size() == 1);
  CHECK_FALSE(parsed.is_series);
  const TestRequest& r = parsed.tests.front();
  CHECK(r.name == "CU 200 kPa, loose");
  CHECK(r.quality == Quality::balanced);
  CHECK(r.specimen.shape == SpecimenShape::cylinder);
  CHECK(r.specimen.particles == 5000);
  CHECK(r.test.drainage == Drainage::undrained);
  CHECK(r.test.confining_pressure_pa == 200e3);
  REQUIRE(r.fluid.has_value());
  CHECK(r.fluid->bulk_modulus_pa == 2.2e9);
  CHECK(r.models_pore_fluid());
  REQUIRE(r.test.b_check.has_value());
  CHECK(r.test.b_check->increment_pa == 10e3);
  CHECK(r.output.snapshot_axial_strains == std::vector<double>{0, 0.05, 0.10, 0.15});
  CHECK_FALSE(r.material.per_particle_stiffness);
  CHECK_FALSE(r.material.bonded());

  // 5000 grains of 1.2..1.8 mm fill the 5 x 10 cm cylinder only to porosity ~0.63, so preparation
  // grows them (one factor, ratio kept) to reach 0.42; the parsed request holds the grown sizes.
  CHECK(r.specimen.radius_max_m / r.specimen.radius_min_m == Approx(1.5));
  CHECK(r.specimen.radius_min_m > 0.0012);
  CHECK(uniform_radius_solid_volume(r.specimen) == Approx((1 - 0.42) * specimen_volume(r.specimen)));
  REQUIRE(parsed.notes.size() == 1);
  CHECK(parsed.notes.front().path == "specimen");
}

TEST_CASE("an empty request gets every default", "[request]") {
  const TestRequest r = parse_one("{}");
  const TestRequest defaults;
  CHECK(r.name == defaults.name);
  CHECK(r.quality == Quality::balanced);
  CHECK(r.specimen.shape == SpecimenShape::cylinder);
  CHECK(r.specimen.diameter_m == 0.05);
  CHECK(r.specimen.height_m == 0.10);
  CHECK(r.specimen.particles == 5000);
  CHECK(r.specimen.porosity == 0.42);
  CHECK(r.specimen.gradation.empty());
  CHECK(r.material == defaults.material);
  CHECK_FALSE(r.fluid.has_value());
  CHECK_FALSE(r.models_pore_fluid());
  CHECK(r.test.drainage == Drainage::drained);
  CHECK(r.test.confining_pressure_pa == 100e3);
  CHECK_FALSE(r.test.b_check.has_value());
  CHECK(r.test.loading.type == LoadingType::monotonic);
  CHECK(r.test.loading.axial_strain_rate_per_s == 0.5);
  CHECK(r.test.loading.max_axial_strain == 0.15);
  CHECK(r.numerics.time_step_safety == 0.8);
  CHECK(r.numerics.time_step_bound == TimeStepBound::eigenvalue);
  CHECK(r.numerics.eigenvalue_safety == 0.65);
  CHECK(r.numerics.density_scaling == 1.0);
  CHECK(r.output.record_every_axial_strain == 0.001);
  CHECK(r.output.snapshot_axial_strains == std::vector<double>{0, 0.05, 0.10, 0.15});

  // Derived sizes: the default range's shape, sized so that the grains fill the specimen.
  CHECK(r.specimen.radius_max_m / r.specimen.radius_min_m == Approx(1.5));
  CHECK(uniform_radius_solid_volume(r.specimen) == Approx((1 - 0.42) * specimen_volume(r.specimen)));
  CHECK(2 * r.specimen.radius_max_m < 0.05 / 4);
}

TEST_CASE("snapshot strains follow max_axial_strain when not given", "[request]") {
  CHECK(parse_one(R"({"test": {"loading": {"max_axial_strain": 0.05}}})").output.snapshot_axial_strains ==
        std::vector<double>{0, 0.05});
  CHECK(parse_one(R"({"test": {"loading": {"max_axial_strain": 0.12}}})").output.snapshot_axial_strains ==
        std::vector<double>{0, 0.05, 0.10, 0.12});
  CHECK(parse_one(R"({"output": {"snapshot_axial_strains": []}})").output.snapshot_axial_strains.empty());
}

TEST_CASE("the quality level fills only the knobs the request leaves out", "[request][quality]") {
  CHECK(settings_of(Quality::fast).particles == 1500);
  CHECK(settings_of(Quality::balanced).particles == 5000);
  CHECK(settings_of(Quality::accurate).particles == 15000);

  for (const Quality q : {Quality::fast, Quality::balanced, Quality::accurate}) {
    const std::string name(name_of(q));
    DYNAMIC_SECTION("quality " << name) {
      const TestRequest r = parse_one(R"({"quality": ")" + name + R"("})");
      CHECK(r.quality == q);
      CHECK(r.specimen.particles == settings_of(q).particles);
      CHECK(r.test.loading.axial_strain_rate_per_s == settings_of(q).axial_strain_rate_per_s);
      CHECK(r.numerics.time_step_safety == settings_of(q).time_step_safety);
      CHECK(r.numerics.time_step_bound == settings_of(q).time_step_bound);
      CHECK(r.numerics.eigenvalue_safety == settings_of(q).eigenvalue_safety);
      // More grains, smaller grains: the specimen is filled alike at every level.
      CHECK(uniform_radius_solid_volume(r.specimen) == Approx((1 - 0.42) * specimen_volume(r.specimen)));
    }
  }
  const TestRequest fast = parse_one(R"({"quality": "fast"})");
  CHECK(fast.test.loading.axial_strain_rate_per_s == 1.0);
  CHECK(fast.numerics.time_step_safety == 0.9);
  CHECK(fast.numerics.time_step_bound == TimeStepBound::eigenvalue);
  CHECK(fast.numerics.eigenvalue_safety == 0.85);
  CHECK(settings_of(Quality::fast).max_fluid_coupling_interval == 25);
  CHECK(settings_of(Quality::balanced).max_fluid_coupling_interval == 10);
  const TestRequest accurate = parse_one(R"({"quality": "accurate"})");
  CHECK(accurate.specimen.particles == 15000);
  CHECK(accurate.test.loading.axial_strain_rate_per_s == 0.2);
  CHECK(accurate.numerics.time_step_safety == 0.5);
  CHECK(accurate.numerics.time_step_bound == TimeStepBound::grain);
  CHECK(accurate.specimen.radius_max_m < fast.specimen.radius_max_m);

  SECTION("explicit fields override the quality") {
    const TestRequest r = parse_one(R"({"quality": "accurate", "specimen": {"particles": 2000},
        "test": {"loading": {"axial_strain_rate_per_s": 1.0}}, "numerics": {"time_step_safety": 0.9}})");
    CHECK(r.quality == Quality::accurate);
    CHECK(r.specimen.particles == 2000);
    CHECK(r.test.loading.axial_strain_rate_per_s == 1.0);
    CHECK(r.numerics.time_step_safety == 0.9);
  }
  SECTION("one explicit knob leaves the others to the quality") {
    const TestRequest r = parse_one(R"({"quality": "fast", "specimen": {"particles": 800}})");
    CHECK(r.specimen.particles == 800);
    CHECK(r.test.loading.axial_strain_rate_per_s == 1.0);
    CHECK(r.numerics.time_step_safety == 0.9);
    CHECK(r.numerics.time_step_bound == TimeStepBound::eigenvalue);
  }
}

TEST_CASE("shearing's time-step bound: a safety given alone keeps the grain bound, the eigenvalue safety is capped",
          "[request][quality]") {
  // A safety given alone meant a fraction of the grain bound in shearing too: it still does.
  const TestRequest careful = parse_one(R"({"quality": "fast", "numerics": {"time_step_safety": 0.3}})");
  CHECK(careful.numerics.time_step_bound == TimeStepBound::grain);
  CHECK(careful.numerics.time_step_safety == 0.3);
  const TestRequest e = parse_one(R"({"quality": "accurate", "numerics": {"time_step_bound": "eigenvalue"}})");
  CHECK(e.numerics.time_step_bound == TimeStepBound::eigenvalue);
  CHECK(e.numerics.time_step_safety == settings_of(Quality::accurate).time_step_safety);
  CHECK(e.numerics.eigenvalue_safety == settings_of(Quality::accurate).eigenvalue_safety);
  const TestRequest both = parse_one(
      R"({"quality": "accurate", "numerics": {"time_step_bound": "eigenvalue", "time_step_safety": 0.6, "eigenvalue_safety": 0.7}})");
  CHECK(both.numerics.time_step_bound == TimeStepBound::eigenvalue);
  CHECK(both.numerics.time_step_safety == 0.6);
  CHECK(both.numerics.eigenvalue_safety == 0.7);
  CHECK(parse_one(to_json(both).dump()) == both);  // the round trip keeps them

  const auto too_large = parse(R"({"numerics": {"eigenvalue_safety": 0.9}})");
  REQUIRE(too_large.errors.size() == 1);
  CHECK(too_large.errors[0].path == "numerics.eigenvalue_safety");
  CHECK(too_large.errors[0].message.find("0.85") != std::string::npos);
  const auto unknown = parse(R"({"numerics": {"time_step_bound": "lanczos"}})");
  REQUIRE(unknown.errors.size() == 1);
  CHECK(unknown.errors[0].path == "numerics.time_step_bound");
  CHECK(unknown.errors[0].message.find("eigenvalue") != std::string::npos);
}

TEST_CASE("the quality level brings a slow monotonic test up to its inertial number by density scaling",
          "[request][quality]") {
  const char* kSlow = R"({"quality": "fast", "specimen": {"shape": "cylinder", "diameter_m": 0.05, "height_m": 0.1,
      "particles": 10000, "radius_min_m": 0.0011, "radius_max_m": 0.00165, "porosity": 0.42},
      "test": {"confining_pressure_pa": 200e3, "loading": {"axial_strain_rate_per_s": 0.5}}})";
  // By hand: radii scaled to fill the cylinder at porosity 0.42, d = scale (r_min + r_max),
  // I = rate d sqrt(rho / p'), the scaling (3e-4 / I)^2.
  const double a = 1.1e-3, b = 1.65e-3, mean_r3 = (b * b * b * b - a * a * a * a) / (4 * (b - a));
  const double volume = std::numbers::pi / 4 * 0.05 * 0.05 * 0.1;
  const double scale = std::cbrt(0.58 * volume / (10000 * 4.0 / 3.0 * std::numbers::pi * mean_r3));
  const double inertial = 0.5 * scale * (a + b) * std::sqrt(2650 / 200e3);
  const auto slow = parse(kSlow);
  REQUIRE(slow.ok());
  CHECK(starting_inertial_number(slow.tests[0]) == Approx(inertial).epsilon(1e-9));
  CHECK(slow.tests[0].numerics.density_scaling == Approx(std::pow(3e-4 / inertial, 2)).epsilon(1e-9));
  CHECK(slow.tests[0].numerics.density_scaling == Approx(3.58).margin(0.01));
  // balanced's inertial number is about that of this test: (1.5e-4 / 1.586e-4)^2 < 1.
  std::string text = kSlow;
  text.replace(text.find("fast"), 4, "balanced");
  CHECK(parse(text).tests[0].numerics.density_scaling == 1.0);
  text.replace(text.find("balanced"), 8, "accurate");
  CHECK(parse(text).tests[0].numerics.density_scaling == 1.0);
  // A scaling given is kept, and a fast rate needs none.
  const auto given = parse(R"({"quality": "fast", "numerics": {"density_scaling": 1}, "test": {"loading":
      {"axial_strain_rate_per_s": 0.01}}})");
  REQUIRE(given.ok());
  CHECK(given.tests[0].numerics.density_scaling == 1.0);
  const auto quick = parse(R"({"quality": "fast", "test": {"loading": {"axial_strain_rate_per_s": 0.01}}})");
  REQUIRE(quick.ok());
  CHECK(quick.tests[0].numerics.density_scaling == 100.0);  // the cap
  CHECK(parse(R"({"quality": "fast"})").tests[0].numerics.density_scaling == 1.0);
  // Cyclic loading keeps the real masses (its rate is not a monotonic level's).
  const auto cyclic = parse(R"({"quality": "fast", "test": {"drainage": "constant_volume", "loading": {"type": "cyclic",
      "deviator_amplitude_pa": 20e3, "frequency_hz": 0.1}}})");
  INFO(paths_of(cyclic.errors));
  REQUIRE(cyclic.ok());
  CHECK(cyclic.tests[0].numerics.density_scaling == 1.0);
}

TEST_CASE("a list of confining pressures makes a series", "[request][series]") {
  const auto parsed = parse(R"({"name": "CD", "test": {"confining_pressure_pa": [100e3, 200e3, 300e3, 400e3]}})");
  INFO(paths_of(parsed.errors));
  REQUIRE(parsed.ok());
  CHECK(parsed.is_series);
  REQUIRE(parsed.tests.size() == 4);
  const std::array<double, 4> pressures{100e3, 200e3, 300e3, 400e3};
  const std::array<const char*, 4> names{"CD @ 100 kPa", "CD @ 200 kPa", "CD @ 300 kPa", "CD @ 400 kPa"};
  for (std::size_t i = 0; i < 4; ++i) {
    CHECK(parsed.tests[i].test.confining_pressure_pa == pressures[i]);
    CHECK(parsed.tests[i].name == names[i]);
    // Everything but the pressure, the name and the density scaling (the quality level's, from
    // each pressure's inertial number) is shared.
    TestRequest same = parsed.tests[i];
    CHECK(same.numerics.density_scaling == quality_density_scaling(same));
    same.test.confining_pressure_pa = parsed.tests[0].test.confining_pressure_pa;
    same.name = parsed.tests[0].name;
    same.numerics.density_scaling = parsed.tests[0].numerics.density_scaling;
    CHECK(same == parsed.tests[0]);
  }

  const auto single_item = parse(R"({"test": {"confining_pressure_pa": [150e3]}})");
  REQUIRE(single_item.ok());
  CHECK(single_item.is_series);
  REQUIRE(single_item.tests.size() == 1);
  CHECK(single_item.tests[0].name == "triaxial test @ 150 kPa");

  const auto number = parse(R"({"test": {"confining_pressure_pa": 150e3}})");
  REQUIRE(number.ok());
  CHECK_FALSE(number.is_series);
  CHECK(number.tests[0].name == "triaxial test");
}

TEST_CASE("alternatives: cuboid, per-particle stiffness, gradation, cyclic", "[request]") {
  SECTION("cuboid takes width_m") {
    const TestRequest r = parse_one(R"({"specimen": {"shape": "cuboid", "width_m": 0.06}})");
    CHECK(r.specimen.shape == SpecimenShape::cuboid);
    CHECK(r.specimen.width_m == 0.06);
  }
  SECTION("kn_n_per_m selects per-particle stiffness; ks follows the stiffness ratio") {
    const TestRequest r = parse_one(R"({"material": {"kn_n_per_m": 2e5, "stiffness_ratio": 0.25}})");
    CHECK(r.material.per_particle_stiffness);
    CHECK(r.material.kn_n_per_m == 2e5);
    CHECK(r.material.ks_n_per_m == Approx(5e4));
    const TestRequest both = parse_one(R"({"material": {"kn_n_per_m": 2e5, "ks_n_per_m": 1e5}})");
    CHECK(both.material.stiffness_ratio == Approx(0.5));
  }
  SECTION("a gradation sets the radius range") {
    const TestRequest r = parse_one(R"({"specimen": {"particles": 4000,
        "gradation": [[0.0025, 0], [0.003, 40], [0.0035, 100]], "gradation_scale": 1.0}})");
    REQUIRE(r.specimen.gradation.size() == 3);
    CHECK(r.specimen.radius_max_m / r.specimen.radius_min_m == Approx(0.0035 / 0.0025));
    CHECK(r.specimen.radius_max_m == Approx(r.specimen.gradation_scale * 0.0035 / 2));
  }
  SECTION("cyclic loading with a deviator amplitude") {
    const TestRequest r = parse_one(R"({"test": {"drainage": "constant_volume",
        "loading": {"type": "cyclic", "deviator_amplitude_pa": 30e3, "cycles": 10, "frequency_hz": 2}}})");
    CHECK(r.test.loading.type == LoadingType::cyclic);
    CHECK(r.test.loading.deviator_amplitude_pa == 30e3);
    CHECK_FALSE(r.test.loading.axial_strain_amplitude.has_value());
    CHECK(r.test.loading.cycles == 10);
  }
  SECTION("a fluid at constant volume is accepted, kept and noted as unused") {
    const auto parsed = parse(R"({"fluid": {}, "test": {"drainage": "constant_volume"}})");
    REQUIRE(parsed.ok());
    CHECK(parsed.tests[0].fluid.has_value());
    CHECK_FALSE(parsed.tests[0].models_pore_fluid());
    REQUIRE(find_path(parsed.notes, "fluid") != nullptr);
    CHECK_THAT(find_path(parsed.notes, "fluid")->message, Catch::Contains("constant_volume"));
  }
}

// JSON parsed from text holds a non-negative integer as unsigned; one built in C++ from an int is
// signed, and is the same seed.
TEST_CASE("a seed built in C++ as a signed integer is taken; a negative one is refused", "[request]") {
  nlohmann::json j = nlohmann::json::object();
  j["specimen"]["seed"] = 7;  // int: number_integer, not number_unsigned
  REQUIRE(j["specimen"]["seed"].is_number_unsigned() == false);
  const auto parsed = parse_request(j);
  REQUIRE(parsed.ok());
  CHECK(parsed.tests.at(0).specimen.seed == 7);
  j["specimen"]["seed"] = -7;
  const auto refused = parse_request(j);
  REQUIRE_FALSE(refused.ok());
  CHECK(refused.errors.at(0).path == "specimen.seed");
}

TEST_CASE("parse_request(to_json(r)) reproduces r", "[request][roundtrip]") {
  std::vector<std::string> bodies = {
      "{}",
      kIssueExample,
      R"({"quality": "fast", "specimen": {"shape": "cuboid", "width_m": 0.04, "height_m": 0.09, "seed": 18446744073709551615}})",
      R"({"specimen": {"particles": 3000, "gradation": [[0.002, 10], [0.003, 60], [0.004, 100]], "gradation_scale": 1.2}})",
      R"({"material": {"kn_n_per_m": 1.5e5, "bond_normal_strength_n": 2, "bond_shear_strength_n": 1}})",
      R"({"fluid": {"permeability_m2": 1e-11, "cell_size_m": 0.015, "solver": "explicit", "max_bulk_modulus_ratio": 20},
          "test": {"drainage": "drained", "drainage_boundary": "all_sides", "back_pressure_pa": 300e3}})",
      R"({"test": {"drainage": "constant_volume", "loading": {"type": "cyclic", "axial_strain_amplitude": 0.01,
          "cycles": 5}}, "output": {"snapshot_axial_strains": [0.01, 0.02]}})",
      R"({"name": "s", "test": {"confining_pressure_pa": [50e3, 125.5e3]}})",
  };
  for (const auto& file : std::filesystem::directory_iterator(kSource / "presets"))
    bodies.push_back(json::parse(read_text(file.path()))["request"].dump());

  for (const auto& body : bodies) {
    const auto first = parse(body);
    INFO(body << "\n" << paths_of(first.errors));
    REQUIRE(first.ok());
    for (const TestRequest& r : first.tests) {
      const json written = to_json(r);
      const auto again = parse_request(written);
      INFO(written.dump(1) << "\n" << paths_of(again.errors));
      REQUIRE(again.ok());
      REQUIRE(again.tests.size() == 1);
      CHECK(again.tests[0] == r);
      CHECK(to_json(again.tests[0]) == written);
      CHECK(again.notes.empty());  // nothing left to resolve
    }
  }
}

TEST_CASE("malformed and out-of-range requests are refused with the field's path", "[request][refusal]") {
  struct Case {
    const char* body;
    const char* path;
    const char* says;  // a piece of the message
  };
  const Case cases[] = {
      // types and shape of the body
      {R"([1, 2])", "", "JSON object"},
      {R"({"name": 5})", "name", "string"},
      {R"({"name": ""})", "name", "non-empty"},
      {R"({"quality": "ultra"})", "quality", "\"fast\", \"balanced\" or \"accurate\""},
      {R"({"specimen": 3})", "specimen", "object"},
      {R"({"specimen": {"porosity": "0.4"}})", "specimen.porosity", "number"},
      {R"({"specimen": {"shape": "sphere"}})", "specimen.shape", "\"cylinder\" or \"cuboid\""},
      {R"({"test": {"drainage": "partially"}})", "test.drainage", "\"constant_volume\""},
      {R"({"test": {"drainage_boundary": "top"}})", "test.drainage_boundary", "\"all_sides\""},
      {R"({"test": {"loading": {"type": "static"}}})", "test.loading.type", "\"cyclic\""},
      {R"({"fluid": {"solver": "magic"}})", "fluid.solver", "\"explicit\""},
      {R"({"test": {"loading": []}})", "test.loading", "object"},
      // unknown keys
      {R"({"speciman": {}})", "speciman", "did you mean \"specimen\""},
      {R"({"specimen": {"diametr_m": 0.05}})", "specimen.diametr_m", "diameter_m"},
      {R"({"material": {"per_particle_stiffness": true}})", "material.per_particle_stiffness", "known fields"},
      {R"({"test": {"loading": {"rate": 1}}})", "test.loading.rate", "axial_strain_rate_per_s"},
      {R"({"test": {"b_check": {"increment": 1}}, "fluid": {}})", "test.b_check.increment", "increment_pa"},
      // ranges
      {R"({"specimen": {"particles": 5}})", "specimen.particles", "[10, 2000000]"},
      {R"({"specimen": {"particles": 3000000}})", "specimen.particles", "got 3000000"},
      {R"({"specimen": {"particles": 1000.5}})", "specimen.particles", "integer"},
      {R"({"specimen": {"porosity": 0.9}})", "specimen.porosity", "[0.2, 0.7], got 0.9"},
      {R"({"specimen": {"porosity": 0.1}})", "specimen.porosity", "got 0.1"},
      {R"({"specimen": {"radius_min_m": 0, "radius_max_m": 0.001}})", "specimen.radius_min_m", "(0, 0.1]"},
      {R"({"specimen": {"height_m": 0.001}})", "specimen.height_m", "[0.005, 2]"},
      {R"({"specimen": {"seed": -1}})", "specimen.seed", "integer"},
      {R"({"specimen": {"preparation_friction": -0.1}})", "specimen.preparation_friction", "[0, 10]"},
      {R"({"material": {"friction": 11}})", "material.friction", "[0, 10], got 11"},
      {R"({"material": {"local_damping": 1}})", "material.local_damping", "[0, 1)"},
      {R"({"material": {"density_kg_m3": 0}})", "material.density_kg_m3", "got 0"},
      {R"({"material": {"contact_modulus_pa": -5e7}})", "material.contact_modulus_pa", "got -5e7"},
      {R"({"material": {"bond_normal_strength_n": -1}})", "material.bond_normal_strength_n", "[0, 1e9]"},
      {R"({"fluid": {"bulk_modulus_pa": 0}})", "fluid.bulk_modulus_pa", "got 0"},
      {R"({"fluid": {"viscosity_pa_s": -1e-3}})", "fluid.viscosity_pa_s", "got -0.001"},
      {R"({"fluid": {"max_bulk_modulus_ratio": 0.5}})", "fluid.max_bulk_modulus_ratio", "never reduce"},
      {R"({"test": {"confining_pressure_pa": 0}})", "test.confining_pressure_pa", "[1, 1e8], got 0"},
      {R"({"test": {"confining_pressure_pa": 2e8}})", "test.confining_pressure_pa", "got 2e8"},
      {R"({"test": {"confining_pressure_pa": [100e3, -5, 300e3]}})", "test.confining_pressure_pa[1]", "got -5"},
      {R"({"test": {"confining_pressure_pa": [100e3, "200 kPa"]}})", "test.confining_pressure_pa[1]", "number"},
      {R"({"test": {"confining_pressure_pa": []}})", "test.confining_pressure_pa", "non-empty list"},
      {R"({"test": {"confining_pressure_pa": [100e3, 100e3]}})", "test.confining_pressure_pa[1]", "distinct"},
      {R"({"test": {"back_pressure_pa": -1}})", "test.back_pressure_pa", "got -1"},
      {R"({"test": {"loading": {"axial_strain_rate_per_s": 0}}})", "test.loading.axial_strain_rate_per_s", "(0, 100]"},
      {R"({"test": {"loading": {"axial_strain_rate_per_s": 500}}})", "test.loading.axial_strain_rate_per_s", "got 500"},
      {R"({"test": {"loading": {"max_axial_strain": 0.6}}})", "test.loading.max_axial_strain", "(0, 0.5]"},
      {R"({"test": {"loading": {"cycles": 0}}})", "test.loading.cycles", "integer"},
      {R"({"test": {"consolidation": {"stress_tolerance": 0}}})", "test.consolidation.stress_tolerance", "(0, 0.1]"},
      {R"({"numerics": {"time_step_safety": 1.5}})", "numerics.time_step_safety", "(0, 1], got 1.5"},
      {R"({"numerics": {"density_scaling": 0.5}})", "numerics.density_scaling", "got 0.5"},
      {R"({"output": {"record_every_axial_strain": 0}})", "output.record_every_axial_strain", "(0, 0.1]"},
      {R"({"output": {"snapshot_axial_strains": 0.1}})", "output.snapshot_axial_strains", "list"},
      {R"({"output": {"snapshot_axial_strains": [0, 0.1, 0.05]}})", "output.snapshot_axial_strains[2]", "increase"},
      {R"({"output": {"snapshot_axial_strains": [0, 0.05, 0.2]}})", "output.snapshot_axial_strains[2]",
       "max_axial_strain = 0.15"},
      {R"({"output": {"snapshot_axial_strains": [0, -0.01]}})", "output.snapshot_axial_strains[1]", "got -0.01"},
      // across fields
      {R"({"specimen": {"shape": "cuboid", "diameter_m": 0.05}})", "specimen.diameter_m", "cuboid"},
      {R"({"specimen": {"width_m": 0.05}})", "specimen.width_m", "cylinder"},
      {R"({"specimen": {"height_m": 0.5}})", "specimen.height_m", "height_m / diameter_m"},
      {R"({"specimen": {"radius_min_m": 0.002, "radius_max_m": 0.001}})", "specimen.radius_max_m", ">= radius_min_m"},
      {R"({"specimen": {"radius_min_m": 0.001}})", "specimen.radius_max_m", "together"},
      {R"({"specimen": {"particles": 20000, "radius_min_m": 0.0012, "radius_max_m": 0.0018}})", "specimen.particles",
       "at most"},
      {R"({"specimen": {"particles": 50, "radius_min_m": 0.004, "radius_max_m": 0.006}})", "specimen.radius_max_m",
       "largest grain"},
      {R"({"specimen": {"particles": 50}})", "specimen.particles", "at least"},
      {R"({"specimen": {"gradation": [[0.001, 0], [0.002, 100]], "radius_min_m": 0.001, "radius_max_m": 0.002}})",
       "specimen.gradation", "not both"},
      {R"({"specimen": {"gradation_scale": 10}})", "specimen.gradation_scale", "give gradation"},
      {R"({"specimen": {"gradation": [[0.001, 0]]}})", "specimen.gradation", "at least two"},
      {R"({"specimen": {"gradation": [[0.002, 0], [0.001, 100]]}})", "specimen.gradation[1][0]", "increase"},
      {R"({"specimen": {"gradation": [[0.001, 50], [0.002, 30], [0.003, 100]]}})", "specimen.gradation[1][1]",
       "not decrease"},
      {R"({"specimen": {"gradation": [[0.001, 0], [0.002, 90]]}})", "specimen.gradation[1][1]", "last point"},
      {R"({"specimen": {"gradation": [[0.001, 0], [0.002]]}})", "specimen.gradation[1]", "[size_m, percent_passing]"},
      {R"({"specimen": {"gradation": [[0.001, 0], [0.002, 120]]}})", "specimen.gradation[1][1]", "[0, 100]"},
      {R"({"material": {"contact_modulus_pa": 5e7, "kn_n_per_m": 1e5}})", "material.kn_n_per_m", "not both"},
      {R"({"material": {"ks_n_per_m": 1e5}})", "material.ks_n_per_m", "needs kn_n_per_m"},
      {R"({"material": {"kn_n_per_m": 1e5, "ks_n_per_m": 5e4, "stiffness_ratio": 0.5}})", "material.stiffness_ratio",
       "not both"},
      {R"({"test": {"drainage": "undrained"}})", "fluid", "needs a \"fluid\""},
      {R"({"fluid": null, "test": {"drainage": "undrained"}})", "fluid", "needs a \"fluid\""},
      {R"({"test": {"b_check": {}}})", "test.b_check", "b_check needs the coupled pore fluid (drainage \"undrained\")"},
      {R"({"test": {"drainage": "constant_volume", "b_check": {"increment_pa": 1e4}}})", "test.b_check",
       "got drainage \"constant_volume\""},
      {R"({"fluid": {"permeability_m2": 1e-11, "kozeny_carman_factor": 2}})", "fluid.kozeny_carman_factor",
       "permeability_m2"},
      {R"({"fluid": {"cell_size_m": 0.001}})", "fluid.cell_size_m", "largest grain"},
      {R"({"test": {"loading": {"type": "cyclic"}}})", "test.loading.deviator_amplitude_pa", "neither"},
      {R"({"test": {"loading": {"type": "cyclic", "deviator_amplitude_pa": 1e4, "axial_strain_amplitude": 0.01}}})",
       "test.loading.axial_strain_amplitude", "both"},
      {R"({"test": {"loading": {"deviator_amplitude_pa": 1e4}}})", "test.loading.deviator_amplitude_pa", "cyclic"},
      {R"({"test": {"confining_pressure_pa": [50e3, 100e3],
           "loading": {"type": "cyclic", "deviator_amplitude_pa": 60e3}}})",
       "test.loading.deviator_amplitude_pa", "below the confining pressure (50000 Pa)"},
      {R"({"test": {"loading": {"max_axial_strain": 0.0005}}, "output": {"record_every_axial_strain": 0.001}})",
       "output.record_every_axial_strain", "<= max_axial_strain"},
  };
  CHECK(std::size(cases) >= 30);
  std::set<std::string> distinct_paths;
  for (const Case& c : cases) {
    const auto parsed = parse(c.body);
    INFO("request: " << c.body << "\nerrors:\n" << paths_of(parsed.errors));
    CHECK_FALSE(parsed.ok());
    CHECK(parsed.tests.empty());
    const ValidationError* e = find_path(parsed.errors, c.path);
    REQUIRE(e != nullptr);
    CHECK_THAT(e->message, Catch::Contains(c.says));
    distinct_paths.insert(c.path);
  }
  CHECK(distinct_paths.size() >= 30);
}

TEST_CASE("every error is reported, not only the first", "[request][refusal]") {
  const auto parsed = parse(R"({"quality": "x", "specimen": {"porosity": 2, "colour": "red"},
      "material": {"friction": -1}, "test": {"confining_pressure_pa": [1e3, 0, -1]}, "numerics": {"skin_fraction": 0}})");
  INFO(paths_of(parsed.errors));
  for (const char* path : {"quality", "specimen.porosity", "specimen.colour", "material.friction",
                           "test.confining_pressure_pa[1]", "test.confining_pressure_pa[2]", "numerics.skin_fraction"})
    CHECK(find_path(parsed.errors, path) != nullptr);
  CHECK(parsed.errors.size() == 7);
  const json listed = to_json(parsed.errors);
  REQUIRE(listed.is_array());
  CHECK(listed.size() == parsed.errors.size());
  CHECK(listed[0].at("path").is_string());
  CHECK(listed[0].at("message").is_string());
}

TEST_CASE("a message names the allowed values or fields and what was received", "[request][refusal]") {
  const auto parsed = parse(R"({"specimen": {"porosity": 0.95, "hight_m": 0.1}, "quality": "best"})");
  const auto* porosity = find_path(parsed.errors, "specimen.porosity");
  REQUIRE(porosity != nullptr);
  CHECK(porosity->message == "must be in [0.2, 0.7], got 0.95");
  const auto* typo = find_path(parsed.errors, "specimen.hight_m");
  REQUIRE(typo != nullptr);
  CHECK_THAT(typo->message, Catch::Contains("did you mean \"height_m\"") && Catch::Contains("porosity") &&
                                Catch::Contains("gradation_scale"));
  const auto* quality = find_path(parsed.errors, "quality");
  REQUIRE(quality != nullptr);
  CHECK_THAT(quality->message, Catch::Contains("\"best\""));
}

// A received value quoted in a message is cut short, and the cut must not split a character:
// half a UTF-8 sequence makes the message unwritable as JSON (the fuzzer's find: a string body
// of two-byte letters, cut at byte 57, threw from the error list's dump).
TEST_CASE("a quoted value cut short stays UTF-8", "[request][refusal]") {
  CHECK(clipped("abc", 3) == "abc");
  CHECK(clipped("abcd", 3) == "abc...");
  CHECK(clipped("a\xc5\xbf" "b", 2) == "a...");         // not inside the two-byte letter
  CHECK(clipped("a\xc5\xbf" "b", 3) == "a\xc5\xbf...");  // after it
  std::string letters;
  for (int k = 0; k < 40; ++k) letters += "\xc5\xbf";  // 80 bytes of two-byte letters
  for (const std::string& text : {"\"" + letters + "\"", "\";" + letters + "\"",
                                  "{\"specimen\": {\"" + letters + "\": 1}}", "{\"name\": [\"" + letters + "\"]}"}) {
    const JsonText read = parse_json_text(text);
    REQUIRE(read.ok());
    const auto parsed = parse_request(request_in(read.value));
    REQUIRE_FALSE(parsed.errors.empty());
    INFO(text);
    CHECK_NOTHROW(to_json(parsed.errors).dump());
  }
}

TEST_CASE("name_of spells the JSON strings", "[request]") {
  CHECK(name_of(Quality::balanced) == "balanced");
  CHECK(name_of(SpecimenShape::cuboid) == "cuboid");
  CHECK(name_of(Drainage::constant_volume) == "constant_volume");
  CHECK(name_of(DrainageBoundary::all_sides) == "all_sides");
  CHECK(name_of(LoadingType::cyclic) == "cyclic");
  CHECK(name_of(FluidSolver::explicit_) == "explicit");
  CHECK(name_of(FluidSolver::implicit) == "implicit");
}

TEST_CASE("every preset loads and validates", "[presets]") {
  const auto presets = load_presets(kSource / "presets");
  std::vector<std::string> names;
  for (const auto& p : presets) names.push_back(p.name);
  CHECK(std::is_sorted(names.begin(), names.end()));
  CHECK(names == std::vector<std::string>{"bonded-clayey-silt", "constant-volume-series", "coupled-undrained-200kpa",
                                          "cyclic-liquefaction", "dense-dilation", "drained-series",
                                          "loose-static-liquefaction", "quick"});
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(kSource / "presets"))
    files += entry.path().extension() == ".json";
  CHECK(files == presets.size());

  for (const auto& p : presets) {
    INFO(p.name);
    CHECK_FALSE(p.description.empty());
    const auto parsed = parse_request(p.request);
    CHECK(parsed.ok());
  }
  const auto tests = [&](const char* name) { return parse_request(find_preset(presets, name)->request).tests; };

  const auto drained = tests("drained-series");
  REQUIRE(drained.size() == 4);
  for (std::size_t i = 0; i < 4; ++i) {
    CHECK(drained[i].test.drainage == Drainage::drained);
    CHECK(drained[i].test.confining_pressure_pa == 100e3 * double(i + 1));
  }
  const auto cv = tests("constant-volume-series");
  REQUIRE(cv.size() == 4);
  CHECK(cv[3].test.drainage == Drainage::constant_volume);
  CHECK(cv[3].test.confining_pressure_pa == 400e3);

  // The teaching pair: the same grains at two states, the lab finding the preparation.
  const auto loose = tests("loose-static-liquefaction").at(0);
  CHECK(loose.test.drainage == Drainage::constant_volume);
  CHECK(loose.specimen.state == StateMeasure::relative_density);
  CHECK(loose.specimen.relative_density <= 0.1);
  const auto dense = tests("dense-dilation").at(0);
  CHECK(dense.test.drainage == Drainage::constant_volume);
  CHECK(dense.specimen.state == StateMeasure::relative_density);
  CHECK(dense.specimen.relative_density >= 0.8);
  CHECK_FALSE(loose.specimen.preparation_friction.has_value());
  CHECK_FALSE(dense.specimen.preparation_friction.has_value());
  CHECK(loose.specimen.seed == dense.specimen.seed);

  const auto cyclic = tests("cyclic-liquefaction").at(0);
  CHECK(cyclic.test.loading.type == LoadingType::cyclic);
  CHECK(cyclic.test.drainage == Drainage::constant_volume);
  CHECK(cyclic.test.loading.deviator_amplitude_pa.has_value());

  const auto bonded = tests("bonded-clayey-silt").at(0);
  CHECK(bonded.material.bonded());
  CHECK(bonded.test.drainage == Drainage::undrained);
  CHECK(bonded.models_pore_fluid());
  // The seed's soil: a clayey silt's permeability (1e-16..1e-14 m^2) with real water, a B check,
  // and back pressure enough that the water does not cavitate.
  REQUIRE(bonded.fluid->permeability_m2.has_value());
  CHECK(*bonded.fluid->permeability_m2 >= 1e-16);
  CHECK(*bonded.fluid->permeability_m2 <= 1e-14);
  CHECK(bonded.fluid->bulk_modulus_pa == 2.2e9);
  CHECK(bonded.fluid->max_bulk_modulus_ratio == 0);
  CHECK(bonded.test.b_check.has_value());
  CHECK(bonded.test.back_pressure_pa >= 200e3);

  const auto coupled = tests("coupled-undrained-200kpa").at(0);
  CHECK(coupled.models_pore_fluid());
  CHECK(coupled.test.confining_pressure_pa == 200e3);

  const auto quick = tests("quick").at(0);
  CHECK(quick.test.drainage == Drainage::drained);
  CHECK(quick.specimen.shape == SpecimenShape::cuboid);
  CHECK(quick.specimen.particles <= 600);
  CHECK(quick.quality == Quality::fast);
  CHECK(quick.test.loading.max_axial_strain == 0.05);
}

TEST_CASE("a broken preset is an error naming its file", "[presets]") {
  const auto dir = std::filesystem::temp_directory_path() / ("vgl-test-presets-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "good.json") << R"({"name": "good", "description": "fine", "request": {}})";
  SECTION("a refused request") {
    std::ofstream(dir / "bad.json")
        << R"({"name": "bad", "description": "x", "request": {"specimen": {"porosity": 2}}})";
    CHECK_THROWS_WITH(load_presets(dir), Catch::Contains("bad.json") && Catch::Contains("specimen.porosity"));
  }
  SECTION("not JSON") {
    std::ofstream(dir / "broken.json") << "{\"name\": ";
    CHECK_THROWS_WITH(load_presets(dir), Catch::Contains("broken.json") && Catch::Contains("not valid JSON"));
  }
  SECTION("a name that is not the file's") {
    std::ofstream(dir / "other.json") << R"({"name": "another", "description": "x", "request": {}})";
    CHECK_THROWS_WITH(load_presets(dir), Catch::Contains("other.json") && Catch::Contains("another"));
  }
  SECTION("a missing description") {
    std::ofstream(dir / "nodesc.json") << R"({"name": "nodesc", "request": {}})";
    CHECK_THROWS_WITH(load_presets(dir), Catch::Contains("nodesc.json") && Catch::Contains("description"));
  }
  SECTION("only good presets") {
    const auto presets = load_presets(dir);
    REQUIRE(presets.size() == 1);
    CHECK(find_preset(presets, "good") != nullptr);
    CHECK(find_preset(presets, "missing") == nullptr);
  }
  std::filesystem::remove_all(dir);
  CHECK_THROWS_AS(load_presets(dir), PresetError);
}

TEST_CASE("vgl validate names the field and exits non-zero on a bad request", "[cli][request]") {
  const TempFile bad("bad.json", R"({"specimen": {"porosity": 0.95}, "test": {"drainage": "drained", "b_check": {}}})");
  int status = -1;
  const auto out = run_command(std::string(VGL_BINARY) + " validate " + bad.path.string() + " 2>&1", status);
  CHECK(status != 0);
  CHECK_THAT(out, Catch::Contains("specimen.porosity: must be in [0.2, 0.7], got 0.95"));
  CHECK_THAT(out, Catch::Contains("test.b_check: b_check needs the coupled pore fluid"));

  const TempFile garbage("garbage.json", "{\"specimen\": {\"porosity\": 0.4,}}");
  const auto parse_out = run_command(std::string(VGL_BINARY) + " validate " + garbage.path.string() + " 2>&1", status);
  CHECK(status != 0);
  CHECK_THAT(parse_out, Catch::Contains("not valid JSON") && Catch::Contains("line 1, column"));

  run_command(std::string(VGL_BINARY) + " validate /nonexistent/spec.json 2>&1", status);
  CHECK(status != 0);
}

TEST_CASE("vgl validate prints the resolved request of a valid one", "[cli][request]") {
  const TempFile good("good.json", kIssueExample);
  int status = -1;
  const auto out = run_command(std::string(VGL_BINARY) + " validate " + good.path.string() + " 2>/dev/null", status);
  CHECK(status == 0);
  const json resolved = json::parse(out);
  const auto expected = parse(kIssueExample);
  REQUIRE(expected.ok());
  CHECK(resolved == to_json(expected.tests[0]));

  const TempFile series("series.json", R"({"test": {"confining_pressure_pa": [100e3, 200e3, 300e3]}})");
  const auto series_out =
      run_command(std::string(VGL_BINARY) + " validate " + series.path.string() + " 2>&1 >/dev/null", status);
  CHECK(status == 0);
  CHECK_THAT(series_out, Catch::Contains("a series of 3 tests"));
}

TEST_CASE("vgl presets lists every preset and prints one", "[cli][presets]") {
  int status = -1;
  const auto list = run_command(std::string(VGL_BINARY) + " presets", status);
  CHECK(status == 0);
  const auto presets = load_presets(kSource / "presets");
  std::istringstream lines(list);
  std::string line;
  std::size_t i = 0;
  for (; std::getline(lines, line); ++i) {
    REQUIRE(i < presets.size());
    CHECK(line.starts_with(presets[i].name + " "));
    CHECK(line.ends_with(presets[i].description));
  }
  CHECK(i == presets.size());

  const auto quick = run_command(std::string(VGL_BINARY) + " presets quick", status);
  CHECK(status == 0);
  CHECK(json::parse(quick) == find_preset(presets, "quick")->request);

  run_command(std::string(VGL_BINARY) + " presets no-such-preset 2>&1", status);
  CHECK(status != 0);
}

TEST_CASE("docs/request.md documents every field and the code's quality table", "[docs]") {
  const std::string doc = read_text(kSource / "docs" / "request.md");
  REQUIRE_FALSE(doc.empty());

  // Every key path that to_json writes, over requests that take every alternative.
  std::set<std::string> paths;
  const auto collect = [&](auto&& self, const json& j, const std::string& prefix) -> void {
    for (const auto& [key, value] : j.items()) {
      const std::string path = prefix.empty() ? key : prefix + "." + key;
      paths.insert(path);
      if (value.is_object()) self(self, value, path);
    }
  };
  for (const char* body : {kIssueExample, R"({"specimen": {"shape": "cuboid", "gradation": [[0.003, 0], [0.004, 100]]},
                          "material": {"kn_n_per_m": 1e5},
                          "fluid": {"permeability_m2": 1e-11}})"})
    collect(collect, to_json(parse_one(body)), "");
  for (const auto& path : paths) {
    INFO(path);
    CHECK(doc.find("`" + path + "`") != std::string::npos);
  }

  for (const Quality q : {Quality::fast, Quality::balanced, Quality::accurate}) {
    const QualitySettings s = settings_of(q);
    const std::string row_start = "| `" + std::string(name_of(q)) + "` |";
    const auto at = doc.find(row_start);
    INFO(row_start);
    REQUIRE(at != std::string::npos);
    std::istringstream row(doc.substr(at + row_start.size(), doc.find('\n', at) - at - row_start.size()));
    std::string particles, rate, safety, bound, eigen, inertial, interval;
    std::getline(row, particles, '|');
    std::getline(row, rate, '|');
    std::getline(row, safety, '|');
    std::getline(row, bound, '|');
    std::getline(row, eigen, '|');
    std::getline(row, inertial, '|');
    std::getline(row, interval, '|');
    CHECK(std::stoi(particles) == s.particles);
    CHECK(std::stod(rate) == s.axial_strain_rate_per_s);
    CHECK(std::stod(safety) == s.time_step_safety);
    CHECK(bound.find(std::string(name_of(s.time_step_bound))) != std::string::npos);
    CHECK(std::stod(eigen) == s.eigenvalue_safety);
    CHECK((inertial.find("none") != std::string::npos ? 0.0 : std::stod(inertial)) == s.max_inertial_number);
    CHECK(std::stoi(interval) == s.max_fluid_coupling_interval);
  }
}

namespace {
// Every leaf of a schema: dotted path -> its node (objects are walked, not listed).
void schema_leaves(const json& node, const std::string& path, std::map<std::string, json>& out) {
  if (node.contains("properties")) {
    for (const auto& [key, child] : node["properties"].items())
      schema_leaves(child, path.empty() ? key : path + "." + key, out);
    return;
  }
  out[path] = node;
}
void request_leaves(const json& node, const std::string& path, std::set<std::string>& out) {
  if (node.is_object()) {
    for (const auto& [key, child] : node.items()) request_leaves(child, path.empty() ? key : path + "." + key, out);
    return;
  }
  out.insert(path);
}
// {"a": {"b": v}} from "a.b".
json at_path(const std::string& path, const json& value) {
  const auto dot = path.find('.');
  if (dot == std::string::npos) return {{path, value}};
  return {{path.substr(0, dot), at_path(path.substr(dot + 1), value)}};
}
}  // namespace

TEST_CASE("the request schema is the parser's table: same fields, same ranges", "[request][schema]") {
  const json schema = request_schema();
  std::map<std::string, json> leaves;
  schema_leaves(schema, "", leaves);

  // Every field of a resolved request (with a fluid and a B check) is in the schema.
  const auto full = parse_request(json::parse(R"({"fluid": {"permeability_m2": 1e-12, "cell_size_m": 0.02},
      "test": {"drainage": "undrained", "b_check": {}}})"));
  REQUIRE(full.ok());
  std::set<std::string> written;
  request_leaves(to_json(full.tests[0]), "", written);
  for (const auto& path : written) {
    INFO(path);
    CHECK(leaves.count(path) == 1);
  }
  // And the schema names nothing the parser would call unknown.
  for (const auto& [path, node] : leaves) {
    INFO(path);
    const auto r = parse_request(at_path(path, nullptr));
    for (const auto& e : r.errors) CHECK(e.message.find("unknown field") == std::string::npos);
  }

  // Each bound the schema states is the one the parser enforces, at that field's path.
  int bounded = 0;
  for (const auto& [path, node] : leaves) {
    if (node.value("type", json()) != "number" && node.value("type", json()) != "integer" &&
        node.value("type", json()) != json{"number", "null"})
      continue;
    INFO(path);
    if (path == "specimen.seed") continue;  // [0, 2^64 - 1]: nothing beyond it fits in a JSON number we write
    for (const char* key : {"minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"}) {
      if (!node.contains(key)) continue;
      const double bound = node[key].get<double>();
      const bool low = key[0] == 'm' ? std::string(key) == "minimum" : std::string(key) == "exclusiveMinimum";
      const bool exclusive = std::string(key).starts_with("exclusive");
      const double outside = exclusive ? bound : low ? bound - std::max(1.0, std::abs(bound)) : bound * 2 + 1;
      const auto r = parse_request(at_path(path, outside));
      const auto* e = find_path(r.errors, path);
      INFO(key << " " << outside << ": " << paths_of(r.errors));
      REQUIRE(e != nullptr);
      ++bounded;
    }
  }
  CHECK(bounded > 80);

  // Known answers from docs/request.md.
  const auto& porosity = leaves.at("specimen.porosity");
  CHECK(porosity["minimum"] == 0.2);
  CHECK(porosity["maximum"] == 0.7);
  CHECK(porosity["default"] == 0.42);
  CHECK(porosity["x-shown"]["unit"] == "%");
  const auto& cell = leaves.at("test.confining_pressure_pa");
  CHECK(cell["x-unit"] == "Pa");
  CHECK(cell["x-shown"]["unit"] == "kPa");
  CHECK(cell["oneOf"][0]["minimum"] == 1);
  CHECK(cell["default"] == 100e3);
  CHECK(leaves.at("test.drainage")["enum"] == json{"drained", "undrained", "constant_volume"});
  CHECK(leaves.at("material.local_damping")["exclusiveMaximum"] == 1);
  CHECK(leaves.at("fluid.bulk_modulus_pa")["default"] == 2.2e9);
  CHECK(leaves.at("specimen.particles")["x-default-from"] == "quality");
  CHECK_FALSE(leaves.at("specimen.particles").contains("default"));
  CHECK(schema["x-order"].front() == "name");
}
