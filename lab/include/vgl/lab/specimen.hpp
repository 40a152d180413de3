#pragma once
// The specimen at the state the request asks for. The state is the porosity when shearing
// starts (after consolidation to the effective confining stress); the lab reaches it by the
// friction used while the grains grow and are consolidated (a monotone control: no friction
// gives the densest packing, a high one the loosest), found by a bracketed search on the real
// procedure. The prepared specimen is a plain value, kept in a bounded cache keyed by what
// determines it, and shearing always starts from that value, so a reused specimen gives
// bitwise the result of a fresh one.
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <string>
#include <vector>

#include "vgl/engine/grains.hpp"
#include "vgl/engine/pair_list.hpp"
#include "vgl/engine/scene.hpp"
#include "vgl/engine/vec3.hpp"
#include "vgl/engine/walls.hpp"
#include "vgl/lab/estimate.hpp"
#include "vgl/lab/request.hpp"

namespace vgl::lab {

// Everything shearing starts from: grains, walls and the contact history after consolidation.
struct SpecimenState {
  std::vector<engine::Vec3> position, velocity, angular_velocity;
  std::vector<double> radius, kn, ks;
  std::vector<engine::Wall> walls;
  std::vector<std::uint32_t> pair_i, pair_j;  // sorted by (i, j)
  std::vector<engine::Vec3> shear_force, rolling_moment;
  std::vector<std::uint8_t> active;
  double time_s = 0;
  double solid_volume_m3 = 0, mean_diameter_m = 0, radius_scale = 1;
  // How it was made.
  double preparation_friction = 0;
  double porosity = 0;          // when shearing starts
  double densest = 0, loosest = 0;  // the grain set's measured range (0: not measured)
  int preparations = 0;         // specimens made to find this one (the range's included)
  std::uint64_t steps = 0;      // preparation and consolidation, all of them
};

// The densest and loosest packings this grain set reaches at this stress (porosity).
struct PorosityRange {
  double densest = 0, loosest = 0;
  double e_min() const { return densest / (1 - densest); }
  double e_max() const { return loosest / (1 - loosest); }
};

// The porosity (when shearing starts) that preparation frictions gave on one grain set at one
// stress, sorted by friction: the search starts from it, and its ends are e_min and e_max.
struct FrictionCurve {
  std::vector<std::pair<double, double>> points;  // (preparation friction, porosity)
  void add(double friction, double porosity);
  std::optional<double> at(double friction) const;
};

// The preparation frictions that make the densest and the loosest stable packings.
inline constexpr double kDensestFriction = 0.0;
inline constexpr double kLoosestFriction = 1.0;
// The search stops within this of the target porosity.
inline constexpr double kPorosityTolerance = 0.003;

// What the cache keys on: the grain set (for e_min / e_max) and the specimen (with its state).
std::string grain_set_key(const TestRequest& request);
// The grain set at any stress: the curve measured last, which guides a series' next stress.
std::string grains_key(const TestRequest& request);
std::string specimen_key(const TestRequest& request);

namespace detail {
class FolderLock;  // an flock on a lock file in the cache's folder (specimen.cpp)
}

// Prepared specimens and measured porosity ranges, in memory (bounded) and, given a folder, on
// disk beside it (bounded in bytes, least recently used removed first). Thread-safe; processes
// may share the folder (files are written whole and renamed; the curves are merged under a lock).
class SpecimenCache {
 public:
  explicit SpecimenCache(std::filesystem::path dir = {}, std::uintmax_t max_bytes = 2ull << 30,
                         std::size_t max_in_memory = 8);
  std::shared_ptr<const SpecimenState> find(const std::string& key);
  // Whether find(key) would likely find it (in memory, or a file of its name), without reading it.
  bool holds(const std::string& key);
  void keep(const std::string& key, std::shared_ptr<const SpecimenState> state);
  FrictionCurve find_curve(const std::string& key);
  void keep_curve(const std::string& key, const FrictionCurve& curve);
  // One point added to the curve kept under key (others may have added theirs meanwhile);
  // returns the curve with it.
  FrictionCurve add_to_curve(const std::string& key, double friction, double porosity);
  const std::filesystem::path& dir() const { return dir_; }

  // What obtain_specimen did with this cache since it was made (the server's /api/metrics).
  struct Counts {
    std::uint64_t prepared = 0;  // specimens prepared (a search's trials not counted)
    std::uint64_t restored = 0;  // specimens restored from it
    std::uint64_t waits = 0;     // claims that waited for another's preparation (thread or process)
  };
  Counts counts() const { return {prepared_.load(), restored_.load(), waits_.load()}; }
  void count_prepared() { ++prepared_; }
  void count_restored() { ++restored_; }

  // One preparation of a key at a time among the threads sharing this cache (the server's
  // workers) and, given a folder, among the processes sharing the folder (a cluster's jobs, a
  // job array's tasks: an flock on a lock file beside the specimen, which the kernel releases
  // when its holder dies). The first claims it, the others wait until it is released, calling
  // poll at least every 50 ms (it may throw to cancel the wait), then look in the cache again
  // (where the first failed, each then tries for itself). A thread claims a specimen's key
  // before its grain set's range, never the other way round; claiming a key it holds throws.
  // Where the folder takes no locks (read-only, or a file system without them) the claim holds
  // within this process only: other processes may then prepare the same specimen beside it.
  // A claim waits for another process's at most max_wait, then goes on beside it (a lock that
  // outlived its holder: NFSv3 after a node's crash).
  class Claim {
   public:
    Claim(SpecimenCache& cache, std::string key, const std::function<void()>& poll,
          std::chrono::seconds max_wait = std::chrono::hours(2));
    ~Claim();
    Claim(const Claim&) = delete;
    Claim& operator=(const Claim&) = delete;

   private:
    void release_here();
    SpecimenCache& cache_;
    std::string key_;
    std::unique_ptr<detail::FolderLock> folder_;  // the folder's lock file (held, or none there)
  };

 private:
  FrictionCurve curve_locked(const std::string& key);
  void keep_curve_locked(const std::string& key, const FrictionCurve& curve);
  void trim_disk();
  std::filesystem::path dir_;
  std::uintmax_t max_bytes_;
  std::size_t max_in_memory_;
  std::mutex mutex_;
  std::map<std::string, std::pair<std::uint64_t, std::shared_ptr<const SpecimenState>>> memory_;  // use tick
  std::map<std::string, FrictionCurve> curves_;
  std::set<std::string> unsaved_curves_;  // whose last write to the folder failed
  std::uint64_t tick_ = 0;
  std::map<std::string, std::thread::id> claimed_;  // by whom
  std::condition_variable released_;
  std::atomic<std::uint64_t> prepared_{0}, restored_{0}, waits_{0};
};

// Byte images of a specimen (exact doubles), for the disk cache.
std::string serialise(const SpecimenState& state, const std::string& key);
std::optional<SpecimenState> deserialise(const std::string& bytes, const std::string& key);

// The packing's state from its contacts: coordination 2C/N (rattlers included), the mechanical
// coordination (2C - N1) / (N - N0 - N1) without grains of zero or one contact, the fabric
// tensor phi = <n n> over grain contacts, and its deviator's size sqrt(3/2 phi':phi'), signed
// by phi'_zz (positive: contacts lean towards the axis; 0: isotropic).
struct PackingState {
  double coordination = 0, mechanical_coordination = 0;
  double fabric[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  double fabric_anisotropy = 0;
};
PackingState packing_state(const engine::Grains& grains, const engine::PairList& pairs);
nlohmann::json to_json(const PackingState& state);

// One specimen the preparation made: its friction, steps per part, the porosity reached (or
// estimated, where a trial gave up once clearly outside the tolerance).
struct SpecimenCost {
  double friction = 0, porosity = 0;
  std::uint64_t growth_steps = 0, consolidation_steps = 0;
  bool range_end = false;  // the densest or loosest packing, consolidated in full
  bool given_up = false;
};

// What making the specimen cost, split as result.json's cost.phases has it: placement and
// growth (preparation), the servo to the consolidation stress (consolidation), all trials.
struct PreparationCost {
  std::uint64_t growth_steps = 0, consolidation_steps = 0;
  double growth_wall_s = 0, consolidation_wall_s = 0;
  engine::StageSeconds growth_stages, consolidation_stages;  // the engine's share of each
  int specimens = 0;
  std::vector<SpecimenCost> made;  // in the order made
};

// How the specimen was obtained, for result.json.
struct SpecimenReport {
  bool reused = false;
  PreparationCost cost;  // zero when reused
};
// The state's part of result.json: the target, the porosity and void ratio reached and the
// error, e_min / e_max and the relative density where measured, the preparation friction.
nlohmann::json state_summary(const TestRequest& request, const SpecimenState& state, bool reused);

struct PreparationHooks {
  std::function<void(double)> progress;  // fraction of the preparation
  std::function<void()> poll;            // throws TestCancelled
};

// The porosity the request's grains likely reach with no preparation friction (the densest
// end): the search's typical curve at no friction, moved by the walls' and the stress's offset
// (its first guess's). Off by about 0.01 of porosity: a 1,200-grain cuboid's was 0.4085, its
// densest end 0.3981. The estimate's span makes room for that end below it (lab/estimate.hpp).
double typical_densest_porosity(const TestRequest& request);

// What the cache holds towards the request's specimen, as obtain_specimen() would use it: the
// specimen itself; a preparation friction the search would remake (a measured point within the
// tolerance of the target); the range's ends at this stress; or nothing. No cache: nothing.
// look_for_specimen false: what it holds besides the specimen (should that be unreadable).
PreparationKnown known_preparation(const TestRequest& request, SpecimenCache* cache, bool look_for_specimen = true);

// What each test of a submission (a series, a sweep) will find, taken in order: the cache as it
// is, and what the submission's earlier tests will have prepared by then (their specimens, and
// the range of a relative density's grains at its stress). Tests that run side by side wait for
// one another's preparation (SpecimenCache::Claim), so they find it too.
class PreparationPlan {
 public:
  explicit PreparationPlan(SpecimenCache* cache);
  PreparationKnown next(const TestRequest& request);
  // Which earlier test (its place in the calls to next) prepares what the last one finds, its
  // specimen or its grain set's range; none where the cache held it, or nothing is found. A
  // test run beside that one waits for it.
  std::optional<std::size_t> provider() const { return provider_; }

 private:
  SpecimenCache* cache_;
  std::map<std::string, std::size_t> specimens_, ranges_;  // key: the first test that needs it
  std::size_t count_ = 0;
  std::optional<std::size_t> provider_;
};

// The specimen for a request: from the cache, or prepared (searching the preparation friction
// unless the request fixes it); while another thread prepares the same one, after it.
// Unreachable states are a SimulationError naming the range.
std::shared_ptr<const SpecimenState> obtain_specimen(const TestRequest& request, SpecimenCache* cache,
                                                     const PreparationHooks& hooks, SpecimenReport& report);

}  // namespace vgl::lab
