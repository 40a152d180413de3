// The specimen at the state the request asks for: targets reached within the tolerance, the
// relative density through the measured e_min / e_max, refusals with the reachable range, reuse
// bit for bit, and the teaching presets doing what they say.
#include <catch2/catch.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <string>
#include <thread>

#include "support/small_specimen.hpp"
#include "vgl/lab/estimate.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/specimen.hpp"

using namespace vgl::lab;
using vgl::test::CollectingSink;
namespace fs = std::filesystem;

namespace {

// A small specimen whose state the lab controls: a cuboid of 500 grains, constant volume.
TestRequest state_test(std::uint64_t seed, double confining_pa) {
  TestRequest r = vgl::test::small_test(0.42, 0.0, Drainage::constant_volume, confining_pa);
  r.specimen.particles = 500;
  r.specimen.preparation_friction.reset();
  r.specimen.seed = seed;
  r.test.loading.max_axial_strain = 0.03;
  return r;
}

void with_relative_density(TestRequest& r, double dr) {
  r.specimen.state = StateMeasure::relative_density;
  r.specimen.relative_density = dr;
  r.specimen.porosity = kSizingPorosity;
}

PreparationHooks quiet_hooks() {
  return {[](double) {}, [] {}};
}

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name) {
    path = fs::temp_directory_path() / (name + "-" + std::to_string(std::random_device{}()));
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

bool same_bits(const std::vector<TriaxialRecord>& a, const std::vector<TriaxialRecord>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (std::memcmp(&a[k], &b[k], sizeof(TriaxialRecord)) != 0) return false;
  return true;
}

double porosity_of_e(double e) { return e / (1 + e); }

// A preparation held still in its progress calls (10 s at most in each) until released, so that
// another claim on the same specimen waits meanwhile; started says it got that far.
struct HeldPreparation {
  std::atomic<bool> started{false}, released{false};
  SpecimenReport report;
  std::thread thread;
  HeldPreparation(const TestRequest& request, SpecimenCache& cache) {
    thread = std::thread([this, request, &cache] {
      PreparationHooks h = quiet_hooks();
      h.progress = [this](double) {
        started = true;
        for (int k = 0; k < 2000 && !released; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(5));
      };
      obtain_specimen(request, &cache, h, report);
    });
    for (int k = 0; k < 30000 && !started; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  void release() {
    released = true;
    if (thread.joinable()) thread.join();
  }
  ~HeldPreparation() { release(); }
};

// Two threads obtaining a specimen at once, each its request through its cache.
struct Together {
  SpecimenReport a, b;
  std::shared_ptr<const SpecimenState> sa, sb;
};
Together obtain_together(const TestRequest& ra, SpecimenCache& ca, const TestRequest& rb, SpecimenCache& cb) {
  Together t;
  std::thread first([&] { t.sa = obtain_specimen(ra, &ca, quiet_hooks(), t.a); });
  std::thread second([&] { t.sb = obtain_specimen(rb, &cb, quiet_hooks(), t.b); });
  first.join();
  second.join();
  return t;
}

// A waiter whose fourth poll gives up (throws Cancelled); polls counts them.
struct Cancelled {};
PreparationHooks impatient_hooks(int& polls, std::atomic<bool>& prepared) {
  PreparationHooks h = quiet_hooks();
  h.progress = [&prepared](double) { prepared = true; };
  h.poll = [&polls] {
    if (++polls > 3) throw Cancelled{};
  };
  return h;
}

}  // namespace

TEST_CASE("request: the state as porosity, void ratio or relative density; the preparation friction optional",
          "[specimen]") {
  const auto parse = [](const char* text) { return parse_request(nlohmann::json::parse(text)); };
  const auto e = parse(R"({"specimen": {"void_ratio": 0.7}})");
  REQUIRE(e.ok());
  CHECK(e.tests[0].specimen.state == StateMeasure::void_ratio);
  CHECK(e.tests[0].specimen.porosity == Approx(0.7 / 1.7));
  const auto dr = parse(R"({"specimen": {"relative_density": 0.4}})");
  REQUIRE(dr.ok());
  CHECK(dr.tests[0].specimen.state == StateMeasure::relative_density);
  CHECK(dr.tests[0].specimen.porosity == kSizingPorosity);  // sizes the grains
  CHECK_FALSE(dr.tests[0].specimen.preparation_friction.has_value());
  // The resolved request gives the state as it was asked, and parses to itself.
  const auto resolved = to_json(dr.tests[0]);
  CHECK(resolved["specimen"]["relative_density"] == 0.4);
  CHECK_FALSE(resolved["specimen"].contains("porosity"));
  CHECK(resolved["specimen"]["preparation_friction"].is_null());
  CHECK(parse_request(resolved).tests.at(0) == dr.tests[0]);
  const auto fixed = parse(R"({"specimen": {"porosity": 0.4, "preparation_friction": 0.3}})");
  REQUIRE(fixed.ok());
  CHECK(fixed.tests[0].specimen.preparation_friction == 0.3);
  CHECK(parse_request(to_json(fixed.tests[0])).tests.at(0) == fixed.tests[0]);

  const auto two = parse(R"({"specimen": {"porosity": 0.4, "relative_density": 0.5}})");
  REQUIRE_FALSE(two.ok());
  CHECK(two.errors[0].path == "specimen.relative_density");
  CHECK_THAT(two.errors[0].message, Catch::Contains("one of porosity, void_ratio and relative_density"));
  const auto out = parse(R"({"specimen": {"relative_density": 1.5}})");
  REQUIRE_FALSE(out.ok());
  CHECK(out.errors[0].path == "specimen.relative_density");
  CHECK_THAT(out.errors[0].message, Catch::Contains("[0, 1]"));
}

TEST_CASE("state: a porosity target is reached within 0.003 when shearing starts, and reported", "[specimen]") {
  TestRequest r = state_test(7, 100e3);
  r.specimen.porosity = 0.43;
  SpecimenCache cache;
  SpecimenReport how;
  const auto s = obtain_specimen(r, &cache, quiet_hooks(), how);
  INFO("porosity " << s->porosity << " with preparation friction " << s->preparation_friction << " after "
                   << s->preparations << " specimens");
  CHECK(std::abs(s->porosity - 0.43) <= kPorosityTolerance);
  CHECK(s->preparation_friction > kDensestFriction);
  CHECK(s->preparation_friction < kLoosestFriction);
  // The test itself starts shearing at that porosity, and says so.
  CollectingSink sink;
  const auto res = run_triaxial_reusing(r, sink, 1, &cache);
  REQUIRE_FALSE(sink.records.empty());
  CHECK(sink.records.front().porosity == Approx(s->porosity).margin(1e-4));
  const auto& st = res.summary["state"];
  CHECK(st["reused"] == true);
  CHECK(st["porosity"].get<double>() == s->porosity);
  CHECK(std::abs(st["porosity_error"].get<double>()) <= kPorosityTolerance);
  CHECK(st["preparation_friction"].get<double>() == s->preparation_friction);
  CHECK(st["void_ratio"].get<double>() == Approx(s->porosity / (1 - s->porosity)));
  for (const char* when : {"packing_start_of_shearing", "packing_end_of_shearing"}) {
    INFO(when);
    const auto& p = res.summary[when];
    CHECK(p["coordination"].get<double>() > 2);
    CHECK(p["mechanical_coordination"].get<double>() >= p["coordination"].get<double>());
    const auto& f = p["fabric_tensor"];
    CHECK(f[0][0].get<double>() + f[1][1].get<double>() + f[2][2].get<double>() == Approx(1));
  }
  // Axial compression turns contacts towards the axis.
  CHECK(res.summary["packing_end_of_shearing"]["fabric_anisotropy"].get<double>() >
        res.summary["packing_start_of_shearing"]["fabric_anisotropy"].get<double>());
}

TEST_CASE("state: a porosity beyond this grain set's range is refused with the range", "[specimen]") {
  TestRequest r = state_test(7, 100e3);
  r.specimen.porosity = 0.30;
  SpecimenCache cache;
  SpecimenReport how;
  try {
    obtain_specimen(r, &cache, quiet_hooks(), how);
    FAIL("a porosity of 0.30 was not refused");
  } catch (const SimulationError& e) {
    const std::string m = e.what();
    INFO(m);
    CHECK_THAT(m, Catch::StartsWith("specimen.porosity: porosity 0.3 is denser than the densest packing"));
    CHECK_THAT(m, Catch::Contains("e_min") && Catch::Contains("e_max") && Catch::Contains("ask for a porosity in ["));
  }
  // The range measured, the loose side is refused without another specimen.
  r.specimen.state = StateMeasure::void_ratio;
  r.specimen.void_ratio = 1.2;
  r.specimen.porosity = porosity_of_e(1.2);
  CHECK_THROWS_WITH(obtain_specimen(r, &cache, quiet_hooks(), how),
                    Catch::StartsWith("specimen.void_ratio: void ratio 1.2 (porosity 0.5455) is looser than the "
                                      "loosest packing"));
}

TEST_CASE("reuse: a cached specimen, in memory or from disk, gives the fresh one's curve bit for bit", "[specimen]") {
  TestRequest r = state_test(11, 100e3);
  r.specimen.porosity = 0.44;
  CollectingSink fresh, first, from_disk;
  const auto rf = run_triaxial(r, fresh, 1);
  TempDir dir("vgl-specimens");
  {
    SpecimenCache cache(dir.path);
    const auto r1 = run_triaxial_reusing(r, first, 1, &cache);
    CHECK(r1.summary["state"]["reused"] == false);
  }
  SpecimenCache reopened(dir.path);  // a later process: only the folder is shared
  const auto r2 = run_triaxial_reusing(r, from_disk, 1, &reopened);
  CHECK(r2.summary["state"]["reused"] == true);
  CHECK(r2.cost["phases"]["preparation"]["steps"] == 0);
  REQUIRE(fresh.records.size() > 10);
  CHECK(same_bits(fresh.records, first.records));
  CHECK(same_bits(fresh.records, from_disk.records));
  CHECK(rf.summary["state"]["porosity"] == r2.summary["state"]["porosity"]);
  // The disk cache is bounded: a cap below one specimen keeps none of them.
  TempDir small("vgl-specimens-small");
  SpecimenCache tiny(small.path, 1);
  SpecimenReport how;
  obtain_specimen(r, &tiny, quiet_hooks(), how);
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(small.path)) files += e.path().extension() == ".specimen";
  CHECK(files == 0);
  // A damaged file is not a specimen.
  const auto s = obtain_specimen(r, &reopened, quiet_hooks(), how);
  std::string bytes = serialise(*s, specimen_key(r));
  const auto back = deserialise(bytes, specimen_key(r));
  REQUIRE(back.has_value());
  CHECK(serialise(*back, specimen_key(r)) == bytes);
  CHECK_FALSE(deserialise(bytes.substr(0, bytes.size() - 3), specimen_key(r)).has_value());
  CHECK_FALSE(deserialise(bytes, specimen_key(r) + "x").has_value());
}

// The estimate leaves out what the cache holds, and the preparation then makes exactly what the
// estimate counted: nothing for a cached specimen, no range ends where e_min and e_max are known
// at this stress, one specimen where a measured friction reached the target.
TEST_CASE("reuse: the estimate's preparation is what the cache lets the preparation skip", "[specimen]") {
  TestRequest r = state_test(13, 100e3);
  with_relative_density(r, 0.7);
  TempDir dir("vgl-specimens-known");
  const auto ends_made = [](const SpecimenReport& how) {
    int ends = 0;
    for (const SpecimenCost& m : how.cost.made) ends += m.range_end;
    return ends;
  };
  const RunEstimate nothing = estimate_run(r, 1, false);
  CHECK(known_preparation(r, nullptr) == PreparationKnown::nothing);
  {
    SpecimenCache cache(dir.path);
    CHECK(known_preparation(r, &cache) == PreparationKnown::nothing);
    SpecimenReport how;
    obtain_specimen(r, &cache, quiet_hooks(), how);
    CHECK(ends_made(how) == 2);
    CHECK(known_preparation(r, &cache) == PreparationKnown::specimen);
    const RunEstimate cached = estimate_run(r, 1, false, PreparationKnown::specimen);
    CHECK(cached.preparation.steps == 0);
    CHECK(cached.specimens_made == 0);
    SpecimenReport again;
    obtain_specimen(r, &cache, quiet_hooks(), again);
    CHECK(again.reused);
    CHECK(again.cost.specimens == 0);
    CHECK(again.cost.growth_steps + again.cost.consolidation_steps == 0);
  }
  // Another relative density of the same grains at the same stress: the range is known.
  TestRequest other = r;
  other.specimen.relative_density = 0.3;
  SpecimenCache reopened(dir.path);  // a later process: only the folder is shared
  REQUIRE(known_preparation(other, &reopened) == PreparationKnown::range);
  const RunEstimate with_range = estimate_run(other, 1, false, PreparationKnown::range);
  const auto steps_of = [](const SpecimenReport& h) {
    return static_cast<double>(h.cost.growth_steps + h.cost.consolidation_steps);
  };
  SpecimenReport how;
  const auto s = obtain_specimen(other, &reopened, quiet_hooks(), how);
  CHECK(ends_made(how) == 0);
  CHECK(how.cost.specimens >= 1);
  // The trials alone: within the trials' scatter (1-4 a seed), the estimate's range, and far
  // below the estimate with the ends (those take most of it).
  INFO("range: made " << steps_of(how) << " steps, estimated " << with_range.preparation.steps << " in ["
                      << with_range.preparation_steps_least << ", " << with_range.preparation_steps_most << "]");
  CHECK(steps_of(how) >= with_range.preparation_steps_least);
  CHECK(steps_of(how) <= with_range.preparation_steps_most);
  CHECK(steps_of(how) < 0.5 * nothing.preparation.steps);
  // Its specimen forgotten, the friction that made it is not: one specimen, remade.
  for (const auto& e : fs::directory_iterator(dir.path))
    if (e.path().extension() == ".specimen") fs::remove(e.path());
  SpecimenCache forgetful(dir.path);
  REQUIRE(known_preparation(other, &forgetful) == PreparationKnown::friction);
  const RunEstimate with_friction = estimate_run(other, 1, false, PreparationKnown::friction);
  CHECK(with_friction.specimens_made == 1);
  SpecimenReport remade;
  const auto s2 = obtain_specimen(other, &forgetful, quiet_hooks(), remade);
  CHECK(remade.cost.specimens == 1);
  CHECK(ends_made(remade) == 0);
  INFO("friction: made " << steps_of(remade) << " steps, estimated " << with_friction.preparation.steps);
  CHECK(steps_of(remade) >= with_friction.preparation_steps_least);  // full specimens: 0.85-1.69 of it
  CHECK(steps_of(remade) <= with_friction.preparation_steps_most);
  CHECK(remade.cost.made.front().friction == s->preparation_friction);
  CHECK(s2->porosity == s->porosity);  // the same friction makes the same specimen, bit for bit
  // The loosest state (relative density 0) is the loosest end itself: remade as that end.
  TestRequest loosest = r;
  loosest.specimen.relative_density = 0;
  REQUIRE(known_preparation(loosest, &forgetful) == PreparationKnown::loosest_end);
  const RunEstimate as_end = estimate_run(loosest, 1, false, PreparationKnown::loosest_end);
  SpecimenReport end;
  obtain_specimen(loosest, &forgetful, quiet_hooks(), end);
  CHECK(end.cost.specimens == 1);
  CHECK(ends_made(end) == 1);
  INFO("loosest end: made " << steps_of(end) << " steps, estimated " << as_end.preparation.steps);
  CHECK(steps_of(end) >= as_end.preparation_steps_least);
  CHECK(steps_of(end) <= as_end.preparation_steps_most);
  // A different stress knows nothing yet.
  other.test.confining_pressure_pa = 200e3;
  CHECK(known_preparation(other, &forgetful) == PreparationKnown::nothing);
  // A part file left by a writer killed mid-write goes at the next keep once an hour old; one
  // being written now stays.
  const fs::path stale = dir.path / "a.specimen.1-1.part", fresh = dir.path / "b.specimen.2-2.part";
  std::ofstream(stale) << "half a specimen";
  std::ofstream(fresh) << "half a specimen";
  fs::last_write_time(stale, fs::file_time_type::clock::now() - std::chrono::hours(2));
  forgetful.keep(specimen_key(other), s2);
  CHECK_FALSE(fs::exists(stale));
  CHECK(fs::exists(fresh));
}

// The estimate's range is the scatter its request does not foretell: quick's 600-grain porosity
// search makes 1 to 6 trials, seed by seed (bench/preparation_scatter.py). Its preparation steps
// fall within the range but for the tail: the range reaches quick's 95th percentile over seeds
// 1-16, 2.19 of the central estimate, and seed 4's six trials (2.93) lie above it. Measured at
// seeds 1-8: 0.46-1.88 but seed 4, while the central figure is off by more than 20% at five.
// And a target near the densest packing may end at the densest end.
TEST_CASE("estimate: the preparation's range holds a search's scatter over seeds, and a dense target's densest end",
          "[specimen][estimate]") {
  const auto presets = load_presets(default_presets_dir());
  const Preset* p = find_preset(presets, "quick");
  REQUIRE(p != nullptr);
  TestRequest r = parse_request(p->request).tests.at(0);
  int within = 0;
  const int seeds = 8;
  for (int seed = 1; seed <= seeds; ++seed) {
    r.specimen.seed = seed;
    const RunEstimate e = estimate_run(r, 1, false);
    REQUIRE(e.preparation_steps_least < e.preparation.steps);
    REQUIRE(e.preparation.steps < e.preparation_steps_most);
    REQUIRE(e.seconds_least < e.seconds);
    REQUIRE(e.seconds < e.seconds_most);
    SpecimenReport how;
    obtain_specimen(r, nullptr, quiet_hooks(), how);
    const double made = static_cast<double>(how.cost.growth_steps + how.cost.consolidation_steps);
    INFO("seed " << seed << ": " << how.cost.specimens << " specimens, " << made << " steps; estimated "
                 << e.preparation.steps << " in [" << e.preparation_steps_least << ", " << e.preparation_steps_most << "]");
    CHECK(made >= e.preparation_steps_least);  // at least one trial
    within += made <= e.preparation_steps_most;
  }
  CHECK(within >= seeds - 1);
  // A target near the densest packing: the search steps to no friction and makes the densest end
  // in full, whose frictionless packing creeps (1,200 grains at 0.40: a trial, then that end, five
  // times the trials' estimate). The span makes room for it.
  nlohmann::json dense = p->request;  // the grain sizes follow the count: resolved anew
  dense["specimen"]["particles"] = 1200;
  dense["specimen"]["porosity"] = 0.40;
  r = parse_request(dense).tests.at(0);
  const RunEstimate e = estimate_run(r, 1, false);
  SpecimenReport how;
  obtain_specimen(r, nullptr, quiet_hooks(), how);
  const double made = static_cast<double>(how.cost.growth_steps + how.cost.consolidation_steps);
  INFO("0.40: " << how.cost.specimens << " specimens, " << made << " steps; estimated " << e.preparation.steps << " in ["
                << e.preparation_steps_least << ", " << e.preparation_steps_most << "]");
  REQUIRE(std::any_of(how.cost.made.begin(), how.cost.made.end(), [](const SpecimenCost& m) { return m.range_end; }));
  CHECK(made >= e.preparation_steps_least);
  CHECK(made <= e.preparation_steps_most);
}

// A grading wider than the typical curve's packs denser at the same preparation friction (its
// small grains in the large ones' voids): at radius ratio 2.2, on these four searches, the guess
// that knew no grading landed 0.0104 from the target on average (0.4200-0.4316 for 0.43 and
// 0.44), the one that reads the ratio 0.0043 (bench/search_trials.py --radius-ratio 2.2 over 49
// searches: 73 trials against 123).
TEST_CASE("the search's first guess reads the grading: a wide one packs denser", "[specimen]") {
  const auto presets = load_presets(default_presets_dir());
  const Preset* p = find_preset(presets, "quick");
  REQUIRE(p != nullptr);
  nlohmann::json j = p->request;
  j["specimen"]["particles"] = 1000;
  j["specimen"]["radius_min_m"] = 0.00187;  // ratio 2.2, small enough to be grown to the porosity
  j["specimen"]["radius_max_m"] = 0.00187 * 2.2;
  double error = 0;
  int searches = 0;
  for (const double target : {0.43, 0.44})
    for (const unsigned seed : {1u, 2u}) {  // unsigned: the seed's JSON type, as parsed from text
      j["specimen"]["porosity"] = target;
      j["specimen"]["seed"] = seed;
      const auto parsed = parse_request(j);
      INFO(to_json(parsed.errors).dump());
      REQUIRE(parsed.ok());
      const TestRequest& r = parsed.tests.at(0);
      SpecimenReport how;
      const auto state = obtain_specimen(r, nullptr, quiet_hooks(), how);
      REQUIRE(!how.cost.made.empty());
      const double first = how.cost.made.front().porosity;
      INFO("target " << target << ", seed " << seed << ": first trial " << first << ", " << how.cost.specimens
                     << " specimens, reached " << state->porosity);
      CHECK(std::abs(state->porosity - target) <= kPorosityTolerance);
      error += std::abs(first - target);
      ++searches;
    }
  INFO("mean first-trial error " << error / searches);
  CHECK(error / searches < 0.006);
}

// The server's workers share one cache: a specimen asked twice at once is prepared once, the
// second waits for it (and may be cancelled while it waits); a submission's plan counts what its
// earlier tests will have prepared.
TEST_CASE("reuse: two threads asking for one specimen at once prepare it once", "[specimen]") {
  TestRequest r = state_test(17, 100e3);
  r.specimen.porosity = 0.44;
  SpecimenCache cache;
  const auto [a, b, sa, sb] = obtain_together(r, cache, r, cache);
  REQUIRE(sa);
  REQUIRE(sb);
  CHECK(a.reused != b.reused);  // one made it, the other restored it
  CHECK(a.cost.specimens + b.cost.specimens >= 1);
  CHECK((a.reused ? a : b).cost.specimens == 0);
  CHECK(sa->porosity == sb->porosity);

  // A wait is cancelled by the waiter's poll; the one preparing is not disturbed. The maker holds
  // still until the waiter has given up.
  TestRequest other = r;
  other.specimen.porosity = 0.45;
  HeldPreparation making(other, cache);
  REQUIRE(making.started);  // else the maker failed before its first progress: nothing to wait for
  int polls = 0;
  std::atomic<bool> waiter_prepared{false};
  SpecimenReport d;
  CHECK_THROWS_AS(obtain_specimen(other, &cache, impatient_hooks(polls, waiter_prepared), d), Cancelled);
  making.release();
  CHECK(polls == 4);  // it waited, polling, until its fourth poll gave up
  CHECK_FALSE(waiter_prepared);
  CHECK_FALSE(making.report.reused);
  CHECK(making.report.cost.specimens >= 1);
  CHECK(known_preparation(other, &cache) == PreparationKnown::specimen);

  // The plan of a submission: a sweep over the loading finds its first test's specimen; another
  // relative density of the same grains at the same stress finds the range; no cache, nothing.
  TestRequest dr = state_test(19, 100e3);
  with_relative_density(dr, 0.5);
  TestRequest slower = dr, denser = dr;
  slower.test.loading.axial_strain_rate_per_s *= 0.5;
  denser.specimen.relative_density = 0.8;
  SpecimenCache empty;
  PreparationPlan plan(&empty);
  CHECK(plan.next(dr) == PreparationKnown::nothing);
  CHECK(plan.next(slower) == PreparationKnown::specimen);
  CHECK(plan.next(denser) == PreparationKnown::range);
  PreparationPlan apart(nullptr);
  CHECK(apart.next(dr) == PreparationKnown::nothing);
  CHECK(apart.next(slower) == PreparationKnown::nothing);
}

TEST_CASE(
    "reuse: two caches on one folder (two processes, a cluster's jobs) prepare a specimen once, and a "
    "grain set's range once",
    "[specimen]") {
  // Two caches share nothing in memory: what one makes, the other finds only on disk, and only
  // the folder's lock files keep them from preparing side by side.
  TempDir dir("vgl-specimen-shared");
  SpecimenCache here(dir.path), there(dir.path);
  TestRequest r = state_test(23, 100e3);
  r.specimen.porosity = 0.44;
  const auto [a, b, sa, sb] = obtain_together(r, here, r, there);
  REQUIRE(sa);
  REQUIRE(sb);
  CHECK(a.reused != b.reused);
  CHECK((a.reused ? a : b).cost.specimens == 0);
  CHECK(sa->porosity == sb->porosity);
  const auto ca = here.counts(), cb = there.counts();
  CHECK(ca.prepared + cb.prepared == 1);
  CHECK(ca.restored + cb.restored == 1);

  // Two relative densities of one grain set at one stress, one in each cache: the densest and
  // the loosest packing are made once between them, and each reaches its own state.
  TestRequest loose = state_test(29, 100e3), dense = loose;
  with_relative_density(loose, 0.3);
  with_relative_density(dense, 0.8);
  const auto [c, d, sc, sd] = obtain_together(loose, here, dense, there);
  REQUIRE(sc);
  REQUIRE(sd);
  int ends = 0;
  for (const auto* report : {&c, &d})
    for (const auto& m : report->cost.made) ends += m.range_end ? 1 : 0;
  CHECK(ends == 2);
  REQUIRE(sc->densest > 0);
  CHECK(sc->densest == sd->densest);
  CHECK(sc->loosest == sd->loosest);
  const auto target = [&](const SpecimenState& s, double dr) {
    const double e_min = s.densest / (1 - s.densest), e_max = s.loosest / (1 - s.loosest);
    return porosity_of_e(e_max - dr * (e_max - e_min));
  };
  CHECK(std::abs(sc->porosity - target(*sc, 0.3)) <= kPorosityTolerance);
  CHECK(std::abs(sd->porosity - target(*sd, 0.8)) <= kPorosityTolerance);
  // Each search's points are on the folder's curve for both caches.
  const auto curve_here = here.find_curve(grain_set_key(loose)).points,
             curve_there = there.find_curve(grain_set_key(dense)).points;
  CHECK(curve_here == curve_there);
  CHECK(curve_here.size() >= 4);  // the two ends and at least one trial of each

  // A wait on the other's lock file is cancelled by the waiter's poll and leaves no claim
  // behind: once the maker is done, the same cache restores the specimen.
  TestRequest other = r;
  other.specimen.porosity = 0.45;
  HeldPreparation making(other, here);
  REQUIRE(making.started);
  int polls = 0;
  std::atomic<bool> waiter_prepared{false};
  SpecimenReport f, g;
  CHECK_THROWS_AS(obtain_specimen(other, &there, impatient_hooks(polls, waiter_prepared), f), Cancelled);
  making.release();
  CHECK(polls == 4);
  CHECK_FALSE(waiter_prepared);
  CHECK(obtain_specimen(other, &there, quiet_hooks(), g));
  CHECK(g.reused);
  CHECK_FALSE(making.report.reused);
}

TEST_CASE(
    "reuse: a claim waits for another process's at most its limit; a lock file an hour old goes unless "
    "held",
    "[specimen]") {
  TempDir dir("vgl-specimen-locks");
  SpecimenCache here(dir.path), there(dir.path);
  const auto lock_files = [&] {
    std::set<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir.path))
      if (e.path().extension() == ".lock") files.insert(e.path());
    return files;
  };
  {
    SpecimenCache::Claim held(here, "a key", {});
    const auto t0 = std::chrono::steady_clock::now();
    int polls = 0;
    SpecimenCache::Claim beside(
        there, "a key", [&] { ++polls; }, std::chrono::seconds(1));
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    CHECK(waited >= 1.0);  // it waited for the holder, then went on beside it
    CHECK(waited < 10.0);
    CHECK(polls >= 10);
  }
  CHECK(there.counts().waits == 1);
  CHECK(here.counts().waits == 0);
  const auto first = lock_files();
  REQUIRE(first.size() == 1);
  SpecimenCache::Claim still_held(here, "b key", {});
  std::set<fs::path> second;
  for (const auto& f : lock_files())
    if (!first.count(f)) second.insert(f);
  REQUIRE(second.size() == 1);
  for (const auto& f : lock_files()) fs::last_write_time(f, fs::file_time_type::clock::now() - std::chrono::hours(2));
  here.keep("another key", std::make_shared<const SpecimenState>());  // a keep trims the folder
  CHECK_FALSE(fs::exists(*first.begin()));
  CHECK(fs::exists(*second.begin()));
}

TEST_CASE("series: every pressure starts shearing at the same requested state", "[specimen]") {
  TestRequest r = state_test(5, 50e3);
  with_relative_density(r, 0.5);
  SpecimenCache cache;
  for (double p : {50e3, 400e3}) {
    r.test.confining_pressure_pa = p;
    SpecimenReport how;
    const auto s = obtain_specimen(r, &cache, quiet_hooks(), how);
    const PorosityRange range{s->densest, s->loosest};
    INFO(p << " Pa: porosity " << s->porosity << ", range " << s->densest << " to " << s->loosest);
    REQUIRE(s->loosest > s->densest);
    const double e = s->porosity / (1 - s->porosity);
    CHECK(std::abs(porosity_of_e(range.e_max() - 0.5 * (range.e_max() - range.e_min())) - s->porosity) <=
          kPorosityTolerance);
    CHECK((range.e_max() - e) / (range.e_max() - range.e_min()) == Approx(0.5).margin(0.06));
    // Every specimen made is accounted for: the range's ends (no friction, the loosest) where
    // this stress had none yet, their steps summing to the phase totals, the chosen one listed.
    const auto& made = how.cost.made;
    REQUIRE(made.size() == static_cast<std::size_t>(how.cost.specimens));
    std::uint64_t growth = 0, consolidation = 0;
    int ends = 0;
    bool chosen_listed = false;
    for (const SpecimenCost& m : made) {
      growth += m.growth_steps;
      consolidation += m.consolidation_steps;
      ends += m.range_end;
      CHECK(m.range_end == (m.friction == kDensestFriction || m.friction == kLoosestFriction));
      chosen_listed = chosen_listed || (!m.given_up && m.porosity == s->porosity);
    }
    CHECK(growth == how.cost.growth_steps);
    CHECK(consolidation == how.cost.consolidation_steps);
    CHECK(ends == 2);
    CHECK(chosen_listed);
  }
}

// The presets the teaching page uses, as they are shipped.
TEST_CASE("presets: loose static liquefaction, dense dilation and cyclic liquefaction show what they say",
          "[specimen][presets]") {
  const auto presets = load_presets(default_presets_dir());
  const auto request = [&](const char* name) {
    const Preset* p = find_preset(presets, name);
    REQUIRE(p != nullptr);
    return parse_request(p->request).tests.at(0);
  };
  SpecimenCache cache;  // loose and dense share their grains, so their e_min / e_max
  SECTION("static liquefaction and dilation") {
    CollectingSink loose, dense;
    const auto rl = run_triaxial_reusing(request("loose-static-liquefaction"), loose, 1, &cache);
    const auto rd = run_triaxial_reusing(request("dense-dilation"), dense, 1, &cache);
    REQUIRE(loose.records.size() > 30);
    REQUIRE(dense.records.size() > 30);
    const double s3 = 100e3;
    // Loose: contractive, u up to about sigma'_3, q down to a small fraction of its peak.
    std::size_t ipeak = 0;
    for (std::size_t k = 0; k < loose.records.size(); ++k)
      if (loose.records[k].q_pa > loose.records[ipeak].q_pa) ipeak = k;
    double q_after = loose.records[ipeak].q_pa, u_max = 0;
    for (std::size_t k = ipeak; k < loose.records.size(); ++k) q_after = std::min(q_after, loose.records[k].q_pa);
    for (const auto& x : loose.records) u_max = std::max(u_max, x.pore_pressure_pa);
    INFO("loose: " << rl.summary["state"].dump() << "; peak q " << loose.records[ipeak].q_pa << ", lowest after "
                   << q_after << ", u max " << u_max);
    CHECK(u_max > 0.9 * s3);
    // (0.15 of the peak on these bits; 0.34 on another realisation, every run's last bits changed.)
    CHECK(q_after < 0.4 * loose.records[ipeak].q_pa);
    CHECK(loose.records.back().pore_pressure_pa > 0.8 * s3);
    // Dense: u rises a little, then after phase transformation (the most u, the lowest sigma'_3)
    // it falls below zero; q keeps rising.
    std::size_t iu = 0;
    for (std::size_t k = 0; k < dense.records.size(); ++k)
      if (dense.records[k].pore_pressure_pa > dense.records[iu].pore_pressure_pa) iu = k;
    INFO("dense: " << rd.summary["state"].dump() << "; u max " << dense.records[iu].pore_pressure_pa << " at "
                   << dense.records[iu].axial_strain << ", end u " << dense.records.back().pore_pressure_pa);
    CHECK(dense.records[iu].pore_pressure_pa > 0);
    CHECK(dense.records[iu].axial_strain < 0.05);
    CHECK(dense.records.back().pore_pressure_pa < 0);
    CHECK(dense.records.back().q_pa > 2 * loose.records[ipeak].q_pa);
    // The state the presets name, reached.
    CHECK(rl.summary["state"]["relative_density"].get<double>() < 0.15);
    CHECK(rd.summary["state"]["relative_density"].get<double>() > 0.8);
    CHECK(rl.summary["state"]["e_max"] == rd.summary["state"]["e_max"]);
  }
  SECTION("cyclic liquefaction builds up over several cycles") {
    CollectingSink cyc;
    const auto rc = run_triaxial_reusing(request("cyclic-liquefaction"), cyc, 1, &cache);
    INFO(rc.summary.dump());
    REQUIRE(rc.summary["cycles_to_liquefaction"].is_number());
    CHECK(rc.summary["cycles_to_liquefaction"].get<double>() >= 5);
    // Build-up, not a collapse: after one cycle u is still below half of sigma'_3c.
    const double period = 1 / request("cyclic-liquefaction").test.loading.frequency_hz;
    for (const auto& x : cyc.records)
      if (x.time_s <= period) CHECK(x.pore_pressure_pa < 0.5 * 100e3);
    CHECK(cyc.records.back().pore_pressure_pa > 0.9 * 100e3);
  }
  SECTION("the cyclic preset liquefies at other seeds too, within its cycles") {
    // At CSR 0.21 and 30 cycles only 2 of 6 seeds liquefied (the preset's own among them), so
    // the preset kept its promise by the choice of seed. At CSR 0.27 seeds 1-8 took 9-32 of its
    // 50 cycles; here the slowest and the fastest of them.
    for (std::uint64_t seed : {2, 8}) {
      TestRequest r = request("cyclic-liquefaction");
      r.specimen.seed = seed;
      CollectingSink cyc;
      const auto rc = run_triaxial_reusing(r, cyc, 1, &cache);
      INFO("seed " << seed << ": " << rc.summary.dump());
      REQUIRE(rc.summary["cycles_to_liquefaction"].is_number());
      CHECK(rc.summary["cycles_to_liquefaction"].get<double>() >= 5);
      CHECK(cyc.records.back().pore_pressure_pa > 0.9 * 100e3);
    }
  }
}

TEST_CASE("the state search makes no friction twice but to finish a trial it gave up", "[specimen][search]") {
  // D_r 0.1 on 600 grains of a wide grading: trials come out looser than the loosest end's
  // porosity (the scatter of so few grains). The bracket chosen by porosity then stayed as it was
  // and the next trial made the same friction again, the same specimen bit for bit (seed 25 twice
  // a trial given up, seed 30 twice one in full: 6 and 8 of the 10 preparations allowed).
  for (int seed : {25, 30}) {
    const auto parsed = parse_request(nlohmann::json::parse(R"({
        "specimen": {"shape": "cuboid", "width_m": 0.05, "height_m": 0.10, "particles": 600,
                     "relative_density": 0.1, "seed": )" + std::to_string(seed) +
                                                            R"(,
                     "gradation": [[0.005, 0], [0.0075, 50], [0.010, 100]]},
        "test": {"drainage": "constant_volume", "confining_pressure_pa": 200000,
                 "consolidation": {"unbalanced_force_max": 0.001},
                 "loading": {"type": "monotonic", "max_axial_strain": 0.001}}})"));
    REQUIRE(parsed.ok());
    SpecimenReport how;
    const auto s = obtain_specimen(parsed.tests[0], nullptr, quiet_hooks(), how);
    const auto& made = how.cost.made;
    std::string trials;
    for (const auto& m : made)
      trials +=
          std::to_string(m.friction) + " -> " + std::to_string(m.porosity) + (m.given_up ? " (given up)" : "") + "; ";
    INFO("seed " << seed << ": " << trials);
    for (std::size_t a = 0; a < made.size(); ++a)
      for (std::size_t b = a + 1; b < made.size(); ++b)
        if (made[a].friction == made[b].friction) CHECK((made[a].given_up && !made[b].given_up));
    const PorosityRange range{s->densest, s->loosest};
    const double target = porosity_of_e(range.e_max() - 0.1 * (range.e_max() - range.e_min()));
    CHECK(std::abs(s->porosity - target) <= kPorosityTolerance);
  }
}

// The sweep: two grain sets and two seeds each, loose and dense targets at 50, 200 and 800 kPa.
TEST_CASE(
    "sweep: loose and dense relative densities reached within 0.003 on two grain sets, two seeds, "
    "three stresses",
    "[.sweep]") {
  for (int set = 0; set < 2; ++set)
    for (std::uint64_t seed : {21, 22})
      for (double p : {50e3, 200e3, 800e3}) {
        TestRequest r = state_test(seed, p);
        if (set == 1) {  // a wider grading: diameters 5 to 10 mm, by mass
          r.specimen.gradation = {{0.005, 0}, {0.0075, 50}, {0.010, 100}};
          r.specimen.particles = 600;
        }
        r.test.consolidation.unbalanced_force_max = 1e-3;
        SpecimenCache cache;
        for (double dr : {0.1, 0.85}) {
          with_relative_density(r, dr);
          const auto parsed = parse_request(to_json(r));
          REQUIRE(parsed.ok());
          SpecimenReport how;
          const auto s = obtain_specimen(parsed.tests[0], &cache, quiet_hooks(), how);
          const PorosityRange range{s->densest, s->loosest};
          const double target = porosity_of_e(range.e_max() - dr * (range.e_max() - range.e_min()));
          INFO("set " << set << ", seed " << seed << ", " << p / 1e3 << " kPa, Dr " << dr << ": range " << s->densest
                      << " to " << s->loosest << ", target " << target << ", reached " << s->porosity << " (friction "
                      << s->preparation_friction << ", " << s->preparations << " specimens)");
          CHECK(s->loosest - s->densest > 0.02);
          CHECK(std::abs(s->porosity - target) <= kPorosityTolerance);
        }
      }
}

// The bonded clay preset as shipped, whole (70 s on one thread: a ctest entry of its own).
TEST_CASE("preset bonded-clayey-silt: bonds break, the sealed clay's pore pressure rises, its water stays liquid",
          "[.bonded_preset]") {
  const auto presets = load_presets(default_presets_dir());
  const Preset* p = find_preset(presets, "bonded-clayey-silt");
  REQUIRE(p != nullptr);
  const TestRequest req = parse_request(p->request).tests.at(0);
  CollectingSink sink;
  const auto rc = run_triaxial(req, sink, 1);
  const auto& s = rc.summary;
  const auto& fl = s["fluid"];
  INFO("summary " << s.dump());
  CHECK(sink.records.back().axial_strain > 0.149);
  // Sealed and saturated: B from the check near 1.
  CHECK(fl["sealed"].get<bool>());
  CHECK(s["skempton_b"].get<double>() > 0.98);
  // Bonds: about half break (0.52-0.53 at seeds 1 and 5 with the axis core; 0.51-0.52 at seeds
  // 1, 2, 3 and 5 before it), and with them the cohesive part of the strength goes: the mobilised
  // friction angle falls from the peak by 7.7-9.3 degrees (seeds 5 and 1).
  CHECK(s["bonds_broken"].get<double>() > 0.4 * s["bonds_installed"].get<double>());
  CHECK(s["friction_angle_peak_deg"].get<double>() > s["friction_angle_end_deg"].get<double>() + 5);
  // The pore pressure the collapse releases (82.6-83.6 kPa of excess at the peak of u, seeds 1 and 5).
  CHECK(s["max_pore_pressure_pa"].get<double>() > req.test.back_pressure_pa + 50e3);
  // The water stays liquid: no cell reached the vapour pressure at any fluid step.
  CHECK_FALSE(fl["cavitation"]["reached"].get<bool>());
  CHECK(fl["cavitation"]["min_absolute_pore_pressure_pa"].get<double>() > 2.3e3);
  for (const auto& note : rc.notes) CHECK(note.get<std::string>().find("cavitated") == std::string::npos);
}
