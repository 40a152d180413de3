// The specimen at its state: preparation and consolidation, the search over the preparation
// friction, the measured porosity range of a grain set, and the cache of prepared specimens.
#include "vgl/lab/specimen.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <stdexcept>
#include <thread>

#include <cctype>
#include <cerrno>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <sstream>
#include <type_traits>

#include "vgl/engine/scene.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/triaxial_cell.hpp"

namespace vgl::lab {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Bumped whenever the procedure changes what a key's specimen is (a cached one is then stale).
constexpr int kProcedureVersion = 3;  // 3: the search's first guess reads the walls and the stress
// Growth stops when the grains press on the walls with the consolidation stress (times this).
constexpr double kJamStressFraction = 1.0;
// Specimens the search may make beyond the two of the range.
constexpr int kMaxSearchPreparations = 8;

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string fmt(double v, int digits = 4) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

double effective_stress(const TestRequest& r) { return r.test.confining_pressure_pa - r.test.back_pressure_pa; }

// The search's trial gives up on a specimen whose porosity is clearly outside the target's
// tolerance: a consolidating packing only compacts, and by at most kCompactionPerUnbalance times
// its unbalanced force ratio from here (0.22-0.41 measured on 3,000-grain cylinders; the
// estimate takes kCompactionEstimate). Beyond the tolerance by kAbandonMargin.
constexpr double kCompactionPerUnbalance = 0.5, kCompactionEstimate = 0.3, kAbandonMargin = 0.001;
// Consolidation with the preparation friction, before the material's takes over, need only come
// near equilibrium: this many times the request's limits (the criteria that matter are the final ones).
constexpr double kPreparationFrictionLooseness = 10;

// Where a trial gave up: the porosity then and the one it would have reached (estimated).
struct Abandoned {
  double porosity = 0, estimate = 0;
};
// Given (porosity, unbalanced force ratio, steps so far) at a check: true gives up.
using GiveUp = std::function<bool(double, double, std::uint64_t)>;

// Every wall servo-controlled to the effective confining stress; done when every wall is within
// the tolerance and the unbalanced force below its limit for three checks in a row.
std::optional<Abandoned> consolidate(TriaxialCell& cell, double target, const ConsolidationSpec& c,
                                     const PreparationHooks& hooks, const GiveUp& give_up = {}) {
  auto& scene = cell.scene;
  // The servo may move a wall at most at a strain rate of 1 /s: fast, yet quasi-static.
  const double max_speed = 1.0 * cell.height_m();
  constexpr std::uint64_t kMaxSteps = 2'000'000;
  int converged_checks = 0;
  for (std::uint64_t k = 0;; ++k) {
    cell.servo_isotropic(target, max_speed);
    scene.step();
    if (k % 100 != 0) continue;
    hooks.poll();
    double worst = 0;
    for (std::size_t w = 0; w < scene.walls.size(); ++w)
      worst = std::max(worst, std::abs(cell.wall_stress_pa(w) - target) / target);
    const double unbalanced = scene.unbalanced_force_ratio();
    converged_checks = (worst < c.stress_tolerance && unbalanced < c.unbalanced_force_max) ? converged_checks + 1 : 0;
    if (converged_checks >= 3) {
      cell.stop_walls();
      return std::nullopt;
    }
    if (give_up && give_up(cell.porosity(), unbalanced, k)) {
      cell.stop_walls();
      const double n = cell.porosity();
      return Abandoned{n, n - kCompactionEstimate * std::min(unbalanced, 0.1)};
    }
    if (k >= kMaxSteps)
      throw SimulationError(
          "consolidation did not converge in " + std::to_string(kMaxSteps) + " steps: worst wall stress error " +
          fmt(100 * worst) + "% (tolerance " + fmt(100 * c.stress_tolerance) + "%), unbalanced force " +
          fmt(unbalanced) + " (limit " + fmt(c.unbalanced_force_max) +
          "); likely cause: a specimen too loose to carry the confining pressure, or too low a damping");
  }
}

// A specimen made, or the search's trial given up (no state, its porosity estimated).
struct Made {
  std::optional<SpecimenState> state;
  double porosity = 0;
};

// One specimen with a given preparation friction: grown until it jams, consolidated with that
// friction near equilibrium, then with the material's to the request's criteria (the specimen
// must stand with its own friction). A trial (target > 0) gives up once its porosity is clearly
// outside the target's tolerance.
Made make_jammed(const TestRequest& request, double friction, const PreparationHooks& hooks, PreparationCost& cost,
                 double target_porosity = 0) {
  const double target = effective_stress(request);
  TriaxialCell cell(request);
  const auto cancelled = [&] {
    hooks.poll();
    return false;
  };
  const double band = kPorosityTolerance + kAbandonMargin;
  // Denser than the band already: it only gets denser. Looser: only with the final friction,
  // once it has acted for kLooseCheckSteps (a lower friction lets contacts slip and the packing
  // compact by far more than the unbalanced force said just before), where what is left to
  // compact is bounded by the unbalanced force.
  constexpr std::uint64_t kLooseCheckSteps = 500;
  const GiveUp too_dense = [&](double n, double, std::uint64_t) {
    return target_porosity > 0 && n < target_porosity - band;
  };
  const GiveUp outside = [&](double n, double unbalanced, std::uint64_t k) {
    return too_dense(n, unbalanced, k) || (target_porosity > 0 && k >= kLooseCheckSteps &&
                                           n - kCompactionPerUnbalance * unbalanced > target_porosity + band);
  };
  // The range's ends define e_min and e_max: consolidated in full with their friction too.
  const bool end = friction == kDensestFriction || friction == kLoosestFriction;
  auto t0 = Clock::now();
  std::uint64_t s0 = 0;
  engine::StageSeconds e0;
  std::optional<Abandoned> abandoned;
  try {
    cell.prepare_jammed(friction, kJamStressFraction * target, hooks.progress, cancelled);
    cost.growth_steps += cell.scene.stats.steps;
    cost.growth_wall_s += seconds_since(t0);
    cost.growth_stages += cell.scene.stats.seconds;
    t0 = Clock::now();
    s0 = cell.scene.stats.steps;
    e0 = cell.scene.stats.seconds;
    if (friction != request.material.friction) {
      ConsolidationSpec near = request.test.consolidation;
      if (!end) {
        near.stress_tolerance *= kPreparationFrictionLooseness;
        near.unbalanced_force_max *= kPreparationFrictionLooseness;
      }
      abandoned = consolidate(cell, target, near, hooks, too_dense);
      cell.scene.law.friction = request.material.friction;
      cell.scene.reset_energy_reference();
    }
    if (!abandoned) abandoned = consolidate(cell, target, request.test.consolidation, hooks, outside);
  } catch (const engine::SimulationFailure& e) {
    throw SimulationError("preparation (friction " + fmt(friction) + "): " + e.what());
  }
  cost.consolidation_steps += cell.scene.stats.steps - s0;
  cost.consolidation_wall_s += seconds_since(t0);
  cost.consolidation_stages += cell.scene.stats.seconds - e0;
  ++cost.specimens;
  cost.made.push_back({friction, abandoned ? abandoned->estimate : cell.porosity(), s0, cell.scene.stats.steps - s0,
                       end, abandoned.has_value()});
  if (abandoned) return {std::nullopt, abandoned->estimate};
  SpecimenState s = cell.capture();
  s.preparation_friction = friction;
  s.steps = cell.scene.stats.steps;
  s.preparations = 1;
  const double n = s.porosity;
  return {std::move(s), n};
}

// The expert's way: grains grown to the sizing porosity with a fixed friction, consolidated with
// it; the material's friction takes over when shearing starts.
SpecimenState make_fixed(const TestRequest& request, double friction, const PreparationHooks& hooks,
                         PreparationCost& cost) {
  TriaxialCell cell(request);
  const auto cancelled = [&] {
    hooks.poll();
    return false;
  };
  auto t0 = Clock::now();
  std::uint64_t s0 = 0;
  engine::StageSeconds e0;
  try {
    cell.prepare_to_porosity(friction, hooks.progress, cancelled);
    cost.growth_steps += cell.scene.stats.steps;
    cost.growth_wall_s += seconds_since(t0);
    cost.growth_stages += cell.scene.stats.seconds;
    t0 = Clock::now();
    s0 = cell.scene.stats.steps;
    e0 = cell.scene.stats.seconds;
    consolidate(cell, effective_stress(request), request.test.consolidation, hooks);
  } catch (const engine::SimulationFailure& e) {
    throw SimulationError(std::string("preparation: ") + e.what());
  }
  cost.consolidation_steps += cell.scene.stats.steps - s0;
  cost.consolidation_wall_s += seconds_since(t0);
  cost.consolidation_stages += cell.scene.stats.seconds - e0;
  ++cost.specimens;
  cost.made.push_back({friction, cell.porosity(), s0, cell.scene.stats.steps - s0, false, false});
  SpecimenState s = cell.capture();
  s.preparation_friction = friction;
  s.steps = cell.scene.stats.steps;
  s.preparations = 1;
  return s;
}

// The friction axis the search interpolates on: the porosity changes fast at low friction and
// little at high, x = mu / (mu + 0.1) spreads it more evenly.
double axis_of(double mu) { return mu / (mu + 0.1); }
double friction_of(double x) { return 0.1 * x / (1 - x); }

std::string state_name(const SpecimenSpec& s) {
  switch (s.state) {
    case StateMeasure::void_ratio: return "void ratio " + fmt(s.void_ratio);
    case StateMeasure::relative_density: return "relative density " + fmt(s.relative_density);
    default: return "porosity " + fmt(s.porosity);
  }
}

std::string state_field(const SpecimenSpec& s) { return "specimen." + std::string(name_of(s.state)); }

std::uint64_t fnv1a(const std::string& text) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ull;
  return h;
}

// A file written aside before its rename: a name of this writer's own (the host, the process
// and a count), so that two processes on one folder (on one machine or a cluster's nodes), or
// two caches in one, never write into one part file.
fs::path part_of(const fs::path& file) {
  static std::atomic<std::uint64_t> count{0};
  static const std::string host = [] {
    char name[256] = {};
    if (::gethostname(name, sizeof name - 1) != 0) return std::string("host");
    std::string h(name);
    for (char& c : h)
      if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
    return h;
  }();
  return file.string() + "." + host + "-" + std::to_string(::getpid()) + "-" + std::to_string(++count) + ".part";
}

// Writes bytes to file through a part file renamed into place: a reader sees the old or the
// new file, never a part of one. A failed write (a full disk) leaves the old file and no part,
// and answers false.
bool write_whole(const fs::path& file, const std::string& bytes) {
  const fs::path part = part_of(file);
  std::error_code ec;
  {
    std::ofstream out(part, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) {
      out.close();
      fs::remove(part, ec);
      return false;
    }
  }
  fs::rename(part, file, ec);
  if (ec) fs::remove(part, ec);
  return !ec;
}

std::string file_stem(const std::string& key) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(fnv1a(key)));
  return buf;
}

}  // namespace

namespace detail {
// A lock file in the cache's folder, shared with other processes: flock(2) locks belong to the
// open file (so two caches of one process exclude each other too) and die with their holder.
class FolderLock {
 public:
  enum class Got { held, busy, none };  // none: no lock file here (an unwritable folder, no locks)

  explicit FolderLock(fs::path file) : file_(std::move(file)) {}
  ~FolderLock() { release(); }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

  // Takes it, waiting or not. A file removed (trim_disk) between its opening and its lock is
  // opened again: a lock on a removed file would exclude nobody who opens the name afterwards.
  Got take(bool wait) {
    for (int tries = 0; tries < 100; ++tries) {
      release();
      fd_ = ::open(file_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
      if (fd_ < 0) fd_ = ::open(file_.c_str(), O_RDONLY | O_CLOEXEC);  // flock needs no write access
      if (fd_ < 0) return Got::none;
      int rc;
      while ((rc = ::flock(fd_, wait ? LOCK_EX : LOCK_EX | LOCK_NB)) != 0 && errno == EINTR) {
      }
      if (rc != 0) {
        const bool busy = errno == EWOULDBLOCK;
        release();
        return busy ? Got::busy : Got::none;  // ENOLCK, ENOSYS, EOPNOTSUPP: no locks on this file system
      }
      struct stat held{}, named{};
      if (::fstat(fd_, &held) == 0 && ::stat(file_.c_str(), &named) == 0 && held.st_dev == named.st_dev &&
          held.st_ino == named.st_ino) {
        ::futimens(fd_, nullptr);  // in use: trim_disk leaves it for an hour
        return Got::held;
      }
    }
    release();
    return Got::none;
  }
  void release() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

 private:
  fs::path file_;
  int fd_ = -1;
};
}  // namespace detail

namespace {
using detail::FolderLock;

// ---- Byte images ----

template <class T>
void put(std::string& out, const T& v) {
  static_assert(std::is_trivially_copyable_v<T>);
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <class T>
void put(std::string& out, const std::vector<T>& v) {
  put(out, static_cast<std::uint64_t>(v.size()));
  if (!v.empty()) out.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

struct Reader {
  const std::string& in;
  std::size_t at = 0;
  bool ok = true;
  template <class T>
  void get(T& v) {
    if (at + sizeof v > in.size()) {
      ok = false;
      return;
    }
    std::memcpy(&v, in.data() + at, sizeof v);
    at += sizeof v;
  }
  template <class T>
  void get(std::vector<T>& v) {
    std::uint64_t n = 0;
    get(n);
    if (!ok || n > (in.size() - at) / sizeof(T)) {
      ok = false;
      return;
    }
    v.resize(n);
    if (n) std::memcpy(v.data(), in.data() + at, n * sizeof(T));
    at += n * sizeof(T);
  }
};

// The fields of a state, in one order for writing and reading.
template <class F>
void each_field(SpecimenState& s, F&& f) {
  f(s.position), f(s.velocity), f(s.angular_velocity), f(s.radius), f(s.kn), f(s.ks), f(s.walls);
  f(s.pair_i), f(s.pair_j), f(s.shear_force), f(s.rolling_moment), f(s.active);
  f(s.time_s), f(s.solid_volume_m3), f(s.mean_diameter_m), f(s.radius_scale);
  f(s.preparation_friction), f(s.porosity), f(s.densest), f(s.loosest), f(s.preparations), f(s.steps);
}

constexpr char kMagic[] = "vgl specimen\n";

}  // namespace

// ---- Keys ----

namespace {
json grain_set_json(const TestRequest& r) {
  json full = to_json(r);
  json specimen = full["specimen"];
  for (const char* k : {"porosity", "void_ratio", "relative_density", "preparation_friction"}) specimen.erase(k);
  specimen["sizing_porosity"] = r.specimen.porosity;
  json material = full["material"];
  material.erase("bond_normal_strength_n");  // bonds come after consolidation
  material.erase("bond_shear_strength_n");
  return {{"procedure", kProcedureVersion},
          {"specimen", specimen},
          {"material", material},
          {"effective_stress_pa", effective_stress(r)},
          {"consolidation", full["test"]["consolidation"]},
          {"time_step_safety", r.numerics.time_step_safety},
          {"wall_layout", sizeof(engine::Wall)}};
}
}  // namespace

std::string grain_set_key(const TestRequest& r) { return grain_set_json(r).dump(); }

std::string grains_key(const TestRequest& r) {
  json key = grain_set_json(r);
  key.erase("effective_stress_pa");
  key["any_stress"] = true;
  return key.dump();
}

std::string specimen_key(const TestRequest& r) {
  json key = grain_set_json(r);
  const json specimen = to_json(r)["specimen"];
  for (const char* k : {"porosity", "void_ratio", "relative_density", "preparation_friction"})
    if (specimen.contains(k)) key["state"][k] = specimen[k];
  key["tolerance"] = kPorosityTolerance;
  return key.dump();
}

// ---- Byte images ----

std::string serialise(const SpecimenState& state, const std::string& key) {
  std::string out(kMagic);
  put(out, static_cast<std::uint64_t>(key.size()));
  out += key;
  SpecimenState copy = state;
  each_field(copy, [&](const auto& v) { put(out, v); });
  return out;
}

std::optional<SpecimenState> deserialise(const std::string& bytes, const std::string& key) {
  const std::size_t m = std::strlen(kMagic);
  if (bytes.compare(0, m, kMagic) != 0) return std::nullopt;
  Reader r{bytes, m};
  std::uint64_t n = 0;
  r.get(n);
  if (!r.ok || n > bytes.size() - r.at || bytes.compare(r.at, n, key) != 0) return std::nullopt;
  r.at += n;
  SpecimenState s;
  each_field(s, [&](auto& v) { r.get(v); });
  if (!r.ok || r.at != bytes.size()) return std::nullopt;
  return s;
}

// ---- The cache ----

SpecimenCache::SpecimenCache(fs::path dir, std::uintmax_t max_bytes, std::size_t max_in_memory)
    : dir_(std::move(dir)), max_bytes_(max_bytes), max_in_memory_(std::max<std::size_t>(1, max_in_memory)) {
  if (!dir_.empty()) fs::create_directories(dir_);
}

std::shared_ptr<const SpecimenState> SpecimenCache::find(const std::string& key) {
  std::lock_guard lock(mutex_);
  if (auto it = memory_.find(key); it != memory_.end()) {
    it->second.first = ++tick_;
    return it->second.second;
  }
  if (dir_.empty()) return nullptr;
  const fs::path file = dir_ / (file_stem(key) + ".specimen");
  std::ifstream in(file, std::ios::binary);
  if (!in) return nullptr;
  std::ostringstream bytes;
  bytes << in.rdbuf();
  auto state = deserialise(bytes.str(), key);
  if (!state) return nullptr;  // another key with the same hash, or a stale layout
  std::error_code ec;
  fs::last_write_time(file, fs::file_time_type::clock::now(), ec);  // recently used
  auto shared = std::make_shared<const SpecimenState>(std::move(*state));
  memory_[key] = {++tick_, shared};
  return shared;
}

bool SpecimenCache::holds(const std::string& key) {
  {
    std::lock_guard lock(mutex_);
    if (memory_.count(key)) return true;
  }
  if (dir_.empty()) return false;
  // The file's header names its key (another key may share the hash); the rest is not read.
  std::ifstream in(dir_ / (file_stem(key) + ".specimen"), std::ios::binary);
  const std::size_t m = std::strlen(kMagic);
  std::string head(m + sizeof(std::uint64_t) + key.size(), '\0');
  if (!in.read(head.data(), static_cast<std::streamsize>(head.size()))) return false;
  std::uint64_t n = 0;
  std::memcpy(&n, head.data() + m, sizeof n);
  return head.compare(0, m, kMagic) == 0 && n == key.size() && head.compare(m + sizeof n, n, key) == 0;
}

void SpecimenCache::keep(const std::string& key, std::shared_ptr<const SpecimenState> state) {
  {
    std::lock_guard lock(mutex_);
    memory_[key] = {++tick_, state};
    while (memory_.size() > max_in_memory_) {
      auto oldest = std::min_element(memory_.begin(), memory_.end(),
                                     [](const auto& a, const auto& b) { return a.second.first < b.second.first; });
      memory_.erase(oldest);
    }
  }
  if (dir_.empty()) return;
  // Written outside the lock (megabytes: the server's dry runs look in the cache meanwhile). A
  // full disk costs only the reuse.
  write_whole(dir_ / (file_stem(key) + ".specimen"), serialise(*state, key));
  std::lock_guard lock(mutex_);  // one trim at a time
  trim_disk();
}

void SpecimenCache::trim_disk() {
  std::vector<std::pair<fs::file_time_type, fs::path>> files;
  std::uintmax_t total = 0;
  std::error_code ec;
  const auto now = fs::file_time_type::clock::now();
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    // A part file an hour old is a writer's that was killed mid-write: nobody renames it now.
    if (e.path().extension() == ".part" && now - e.last_write_time(ec) > std::chrono::hours(1)) {
      fs::remove(e.path(), ec);
      continue;
    }
    // A lock file nobody took for an hour and nobody holds now.
    if (e.path().extension() == ".lock" && now - e.last_write_time(ec) > std::chrono::hours(1)) {
      FolderLock unused(e.path());  // removed while held: whoever opened it meanwhile opens it anew
      if (unused.take(false) == FolderLock::Got::held) fs::remove(e.path(), ec);
      continue;
    }
    if (e.path().extension() != ".specimen") continue;
    total += e.file_size(ec);
    files.emplace_back(e.last_write_time(ec), e.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& [time, path] : files) {
    if (total <= max_bytes_) break;
    const auto size = fs::file_size(path, ec);
    if (fs::remove(path, ec)) total -= size;
  }
}

void FrictionCurve::add(double friction, double porosity) {
  auto it = std::lower_bound(points.begin(), points.end(), std::make_pair(friction, -1.0));
  if (it != points.end() && it->first == friction)
    it->second = porosity;
  else
    points.insert(it, {friction, porosity});
}

std::optional<double> FrictionCurve::at(double friction) const {
  for (const auto& [mu, n] : points)
    if (mu == friction) return n;
  return std::nullopt;
}

FrictionCurve SpecimenCache::find_curve(const std::string& key) {
  std::lock_guard lock(mutex_);
  return curve_locked(key);
}

// The folder's curve where it has one (other processes on the folder add to it), else the one
// in memory: no folder, or the last write of this key failed (a full disk, a read-only folder),
// so that the file is older than what this process measured.
FrictionCurve SpecimenCache::curve_locked(const std::string& key) {
  const auto in_memory = [&] {
    const auto it = curves_.find(key);
    return it != curves_.end() ? it->second : FrictionCurve{};
  };
  if (dir_.empty() || unsaved_curves_.count(key)) return in_memory();
  std::ifstream in(dir_ / (file_stem(key) + ".curve.json"));
  if (!in) return in_memory();
  FrictionCurve curve;
  try {
    const json j = json::parse(in);
    if (j.at("key").get<std::string>() != key) return in_memory();  // another key with the same hash
    for (const auto& p : j.at("points")) curve.add(p.at(0).get<double>(), p.at(1).get<double>());
  } catch (const json::exception&) {
    return in_memory();
  }
  curves_[key] = curve;
  return curve;
}

void SpecimenCache::keep_curve(const std::string& key, const FrictionCurve& curve) {
  std::lock_guard lock(mutex_);
  keep_curve_locked(key, curve);
}

FrictionCurve SpecimenCache::add_to_curve(const std::string& key, double friction, double porosity) {
  // Another process's point is not overwritten. Taken before the mutex (a thread of this process
  // holds it only inside the mutex, so threads exclude each other by both), so that a stalled
  // peer holds up this process's points, not its every look into the cache.
  FolderLock across(dir_.empty() ? fs::path() : dir_ / (file_stem(key) + ".curve.lock"));
  if (!dir_.empty()) across.take(true);
  std::lock_guard lock(mutex_);
  FrictionCurve curve = curve_locked(key);
  curve.add(friction, porosity);
  keep_curve_locked(key, curve);
  return curve;
}

void SpecimenCache::keep_curve_locked(const std::string& key, const FrictionCurve& curve) {
  curves_[key] = curve;
  if (dir_.empty()) return;
  json points = json::array();
  for (const auto& [mu, n] : curve.points) points.push_back({mu, n});
  // add_to_curve merges under the folder's lock; keep_curve (a series' guide) replaces it.
  if (write_whole(dir_ / (file_stem(key) + ".curve.json"), json{{"key", key}, {"points", points}}.dump() + "\n"))
    unsaved_curves_.erase(key);
  else
    unsaved_curves_.insert(key);
}

SpecimenCache::Claim::Claim(SpecimenCache& cache, std::string key, const std::function<void()>& poll,
                            std::chrono::seconds max_wait)
    : cache_(cache), key_(std::move(key)) {
  bool waited = false;
  {
    std::unique_lock lock(cache_.mutex_);
    if (const auto it = cache_.claimed_.find(key_);
        it != cache_.claimed_.end() && it->second == std::this_thread::get_id())
      throw std::logic_error("a thread claimed a specimen it holds already (it would wait for itself)");
    waited = cache_.claimed_.count(key_) > 0;
    while (cache_.claimed_.count(key_)) {
      cache_.released_.wait_for(lock, std::chrono::milliseconds(50));
      if (poll) {
        lock.unlock();
        poll();  // a cancelled wait throws here, holding nothing
        lock.lock();
      }
    }
    cache_.claimed_.emplace(key_, std::this_thread::get_id());
  }
  // Then the folder's, against other processes: held by this thread alone now, so one waiter per
  // process at most. Tried every 50 ms for a second, then every 500 ms (a hundred array tasks
  // waiting on a network file system ask its lock server 200 times a second, not 2,000). After
  // max_wait this one prepares beside the holder: a lock that outlives its holder (NFSv3 after
  // a node's crash) must not hold every job up to its time limit.
  try {
    if (!cache_.dir_.empty()) {
      folder_ = std::make_unique<detail::FolderLock>(cache_.dir_ / (file_stem(key_) + ".lock"));
      const auto until = std::chrono::steady_clock::now() + max_wait;
      for (int tick = 0;; ++tick) {
        if ((tick <= 20 || tick % 10 == 0) && folder_->take(false) != detail::FolderLock::Got::busy) break;
        if (std::chrono::steady_clock::now() >= until) break;
        waited = true;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        if (poll) poll();
      }
    }
  } catch (...) {
    release_here();
    throw;
  }
  if (waited) ++cache_.waits_;
}

void SpecimenCache::Claim::release_here() {
  folder_.reset();  // the folder's lock with it
  {
    std::lock_guard lock(cache_.mutex_);
    cache_.claimed_.erase(key_);
  }
  cache_.released_.notify_all();
}

SpecimenCache::Claim::~Claim() { release_here(); }

// ---- Obtaining a specimen ----

namespace {

std::string range_text(const PorosityRange& r, double stress) {
  return "this grain set's densest and loosest packings at " + fmt(stress / 1e3) + " kPa have porosity " +
         fmt(r.densest) + " and " + fmt(r.loosest) + " (void ratio e_min " + fmt(r.e_min()) + ", e_max " +
         fmt(r.e_max()) + ")";
}

// The porosity the request's state means, once the range is known.
double target_porosity(const SpecimenSpec& s, const PorosityRange& range) {
  if (s.state != StateMeasure::relative_density) return s.porosity;
  const double e = range.e_max() - s.relative_density * (range.e_max() - range.e_min());
  return e / (1 + e);
}

// How far this specimen's porosity lies from the typical curve's at the same preparation
// friction: the zone along the walls packs looser, by its share of the volume (the walls' area
// times a grain diameter over the volume), and a higher stress over the contact modulus presses
// the packing denser. Least squares over 73 trial specimens (600-100,000 grains, cylinders and
// cuboids, 100-400 kPa; `bench/first_guess.py`): the first guess lands within the search's
// tolerance for 68% of them, against 12% from the typical curve alone.
constexpr double kOffsetAt0 = -0.00405, kOffsetPerWallShare = 0.0596, kOffsetPerStressOverModulus = -4.49;
// A grading wider than the typical curve's (radius ratio 1.5) packs denser: its small grains sit
// in the large ones' voids. -0.012 of porosity per unit of ratio above 1.5, held beyond 2.5: 23
// trial specimens of ratio 1.56-2.45 (bench/estimate_holdout.py, 2026-12-25) lay 0.012 denser
// than the guess on average at 1.9-2.45, 7% of them within the tolerance. Narrower ones (1.2-1.5,
// 14 trials) showed no offset of their own. A sieve curve's ratio is its whole span (its finest
// to its coarsest size), not this one: no term.
constexpr double kOffsetPerRatioAboveTypical = -0.012, kTypicalRadiusRatio = 1.5, kMostFittedRadiusRatio = 2.5;
double typical_offset(const TestRequest& r) {
  const auto& sp = r.specimen;
  const double side = sp.shape == SpecimenShape::cylinder ? sp.diameter_m : sp.width_m;
  const double area_over_volume = 4 / side + 2 / sp.height_m;  // the sides' and the platens'
  double offset = kOffsetAt0 + kOffsetPerWallShare * area_over_volume * mean_grain_diameter(sp);
  // Per-particle stiffness has no modulus: the stress term is then left at its typical value.
  // Above the fitted stresses (p'/E up to 0.008) it is held there: a straight line would aim the
  // first guess off the curve (1 MPa on 50 MPa: 0.09 of porosity). Below them it runs on to
  // rigid grains (at most 0.009 of porosity): held at 0.002, the guess for stiff grains at a low
  // stress (p'/E 0.0003-0.002: 24 trials of bench/estimate_holdout.py) lay within the tolerance
  // of 9 (0.003 too dense on average); run on, of 14.
  const double stress_over_modulus =
      r.material.per_particle_stiffness ? 0.004 : std::min(effective_stress(r) / r.material.contact_modulus_pa, 0.008);
  if (sp.gradation.empty()) {
    const double ratio = std::min(sp.radius_max_m / sp.radius_min_m, kMostFittedRadiusRatio);
    offset += kOffsetPerRatioAboveTypical * std::max(0.0, ratio - kTypicalRadiusRatio);
  }
  return offset + kOffsetPerStressOverModulus * stress_over_modulus;
}

// The typical curve's porosity at no friction (search_friction's first point).
constexpr double kTypicalDensestPorosity = 0.385;

// The least slope of porosity over the friction axis that a step from one known point assumes
// (the search's step_from).
constexpr double kLeastSearchSlope = 0.08;

// How long a claim waits for another process's preparation of this request's specimen before it
// prepares beside it: four times the whole preparation's estimate on the tables' machine, and
// ten minutes more (a slower CPU, a busier one).
std::chrono::seconds longest_wait(const TestRequest& request) {
  const double prep_s = estimate_run(request, 1, false).preparation.seconds;
  return std::chrono::seconds(600 + static_cast<long long>(4 * std::min(prep_s, 1e6)));
}

// A friction measured before that reached the target (the first, by friction): the search
// remakes it rather than search (the same friction makes the same specimen; a point a trial
// gave up on holds an estimate, within the tolerance only by chance).
std::optional<double> known_hit(const FrictionCurve& curve, double target) {
  for (const auto& [mu, n] : curve.points)
    if (std::abs(n - target) <= kPorosityTolerance) return mu;
  return std::nullopt;
}

}  // namespace

// The preparation friction that reaches the target: regula falsi (Illinois) on the friction
// axis, starting from what earlier requests measured on this grain set at this stress, and from
// a typical curve before anything is known. The ends (no friction, the loosest) are made only
// where the target needs them: a relative density, a target beyond a bracket, a refusal.
SpecimenState search_friction(const TestRequest& request, SpecimenCache* cache, const PreparationHooks& hooks,
                             PreparationCost& cost) {
  const auto& sp = request.specimen;
  const double stress = effective_stress(request);
  const std::string set_key = grain_set_key(request);
  FrictionCurve curve = cache ? cache->find_curve(set_key) : FrictionCurve{};
  int made_count = 0;
  std::optional<SpecimenState> best;
  double target = sp.porosity;
  // A relative density's target is known only once the range's ends are made: they wait here.
  bool target_known = sp.state != StateMeasure::relative_density;
  std::vector<SpecimenState> waiting;
  const auto closer = [&](double n) { return !best || std::abs(n - target) < std::abs(best->porosity - target); };
  // A trial (given the target) gives up once clearly outside the tolerance: its porosity, an
  // estimate, goes on the curve all the same.
  const auto make = [&](double mu, double trial_target = 0) {
    const int slot = made_count++;
    PreparationHooks h = hooks;
    h.progress = [&, slot](double f) { hooks.progress(std::min(0.95, (slot + f) / 4.0)); };
    Made m = make_jammed(request, mu, h, cost, trial_target);
    curve.add(mu, m.porosity);
    if (cache) {  // with what other searches on these grains added meanwhile (the server's workers)
      for (const auto& [f, n] : cache->add_to_curve(set_key, mu, m.porosity).points) curve.add(f, n);
      cache->keep_curve(grains_key(request), curve);  // the latest stress's, for a series
    }
    if (m.state && !target_known) waiting.push_back(std::move(*m.state));
    else if (m.state && closer(m.porosity)) best = std::move(m.state);
    return m.porosity;
  };
  const auto range = [&]() -> PorosityRange {
    auto densest = curve.at(kDensestFriction), loosest = curve.at(kLoosestFriction);
    // One search at a time makes a grain set's ends: another state of the same grains at the
    // same stress (a sweep's next test) waits for them rather than making them twice.
    std::optional<SpecimenCache::Claim> making;
    if ((!densest || !loosest) && cache) {
      making.emplace(*cache, set_key + "\n(range)", hooks.poll, longest_wait(request));
      for (const auto& [f, n] : cache->find_curve(set_key).points) curve.add(f, n);  // made meanwhile?
      densest = curve.at(kDensestFriction);
      loosest = curve.at(kLoosestFriction);
    }
    if (!densest) densest = make(kDensestFriction);
    if (!loosest) loosest = make(kLoosestFriction);
    return {*densest, *loosest};
  };
  const auto refuse = [&](const std::string& why) {
    const PorosityRange r = range();
    return SimulationError(state_field(sp) + ": " + state_name(sp) + why + range_text(r, stress) +
                           "; ask for a porosity in [" + fmt(r.densest) + ", " + fmt(r.loosest) + "]");
  };
  if (!target_known) {
    target = target_porosity(sp, range());
    target_known = true;
    for (auto& s : waiting)  // an end within the tolerance is the specimen: not made twice
      if (closer(s.porosity)) best = std::move(s);
    waiting.clear();
  }
  const std::string as_porosity = sp.state == StateMeasure::porosity ? "" : " (porosity " + fmt(target) + ")";
  // A typical curve for the first guess and the steps towards a bracket: porosity over the
  // friction axis, flat at low friction and steepest between 0.1 and 0.5 (cylinders of 3,000
  // and 10,000 grains at 200 kPa, friction 0.5: 0.391-0.40 at x 0.45, 0.417 at 0.62, 0.422 at
  // 0.73, 0.4435 at 0.83, 0.439-0.445 at the loosest). In a series, the curve these grains
  // gave at another stress is the typical one, where it has two points or more.
  std::vector<std::pair<double, double>> typical = {
      {0.0, kTypicalDensestPorosity}, {0.45, 0.395}, {0.83, 0.44}, {1.0 / 1.1, 0.45}};
  double first_offset = typical_offset(request);  // for the generic curve's first guess only
  if (curve.points.empty() && cache) {
    std::vector<std::pair<double, double>> other;
    for (const auto& [mu, n] : cache->find_curve(grains_key(request)).points) other.emplace_back(axis_of(mu), n);
    bool rising = other.size() >= 2;
    for (std::size_t k = 1; k < other.size(); ++k) rising = rising && other[k].second > other[k - 1].second;
    if (rising) {
      typical = other;
      first_offset = 0;
    }
  }
  // Piecewise linear through the points, extended along the end segments.
  const auto segment = [&](double v, bool by_porosity) {
    std::size_t k = 1;
    while (k + 1 < typical.size() && v > (by_porosity ? typical[k].second : typical[k].first)) ++k;
    return k;
  };
  const auto typical_axis = [&](double n) {  // the x where the typical curve has porosity n
    const std::size_t k = segment(n, true);
    const auto [x0, n0] = typical[k - 1];
    const auto [x1, n1] = typical[k];
    return x0 + (n - n0) * (x1 - x0) / (n1 - n0);
  };
  const auto typical_porosity = [&](double x) {
    const std::size_t k = segment(x, false);
    const auto [x0, n0] = typical[k - 1];
    const auto [x1, n1] = typical[k];
    return n0 + (x - x0) * (n1 - n0) / (x1 - x0);
  };
  // From one known point towards the target: along the typical curve moved through the point,
  // but no further than a slope of kLeastSearchSlope goes. The typical curve is nearly flat below
  // x 0.45 (0.022 per unit of x), where the trial specimens' own curves rise at 0.06-0.11: in
  // 24 searches of 600-5,000 grains (bench/search_trials.py, 2026-12-22) the shifted curve's
  // step into that part went 2-3 times too far, and 15 of them made a third trial (one a range
  // end in full). Replayed on their measured curves (bench/search_step_replay.py), this step
  // lands within the tolerance in 17.
  const auto step_from = [&](double x, double n) {
    const double most = std::abs(target - n) / kLeastSearchSlope;
    return std::clamp(typical_axis(target + typical_porosity(x) - n), x - most, x + most);
  };
  const double x_lo = axis_of(kDensestFriction), x_hi = axis_of(kLoosestFriction);
  double weight_lo = 1, weight_hi = 1;
  int last_side = 0;
  for (int k = 0; k < kMaxSearchPreparations; ++k) {
    if (best && std::abs(best->porosity - target) <= kPorosityTolerance) break;
    // The bracket from every point known: the nearest frictions either side of the target's
    // crossing (the least friction at or above the target, the most below it under that one).
    // Chosen by porosity instead, a trial that came out looser than a higher friction's (the
    // scatter of a few hundred grains) left the bracket as it was, and the next trial made the
    // same friction again: the same specimen, bit for bit (D_r 0.1 on 600 grains, seeds 25 and 30).
    std::optional<std::pair<double, double>> lo, hi;  // (x, porosity)
    const std::optional<double> hit = known_hit(curve, target);
    for (const auto& [mu, n] : curve.points) {
      const double x = axis_of(mu);
      if (n >= target && (!hi || x < hi->first)) hi = {x, n};
    }
    for (const auto& [mu, n] : curve.points) {
      const double x = axis_of(mu);
      if (n < target && (!hi || x < hi->first) && (!lo || x > lo->first)) lo = {x, n};
    }
    double x;
    if (hit) {
      x = axis_of(*hit);  // measured before: the same friction makes the same specimen
    } else if (lo && hi) {
      const double flo = (lo->second - target) * weight_lo, fhi = (hi->second - target) * weight_hi;
      x = lo->first - flo * (hi->first - lo->first) / (fhi - flo);
      const double margin = 0.02 * std::abs(hi->first - lo->first);
      x = std::clamp(x, std::min(lo->first, hi->first) + margin, std::max(lo->first, hi->first) - margin);
    } else if (lo) {  // everything is too dense: a higher friction
      if (curve.at(kLoosestFriction)) throw refuse(as_porosity + " is looser than the loosest packing: ");
      x = std::min(x_hi, step_from(lo->first, lo->second));
    } else if (hi) {  // everything is too loose: a lower friction
      if (curve.at(kDensestFriction)) throw refuse(as_porosity + " is denser than the densest packing: ");
      x = std::max(x_lo, step_from(hi->first, hi->second));
    } else {
      x = std::clamp(typical_axis(target - first_offset), x_lo + 0.05, x_hi - 0.05);
    }
    // The ends and a known hit are the frictions themselves, not their round trip through the
    // axis (which may move the last bit, and the packing with it).
    const double mu = hit              ? *hit
                      : x >= x_hi - 1e-9 ? kLoosestFriction
                      : x <= x_lo + 1e-9 ? kDensestFriction
                                         : friction_of(x);
    const bool end = mu == kLoosestFriction || mu == kDensestFriction;  // the range: made in full
    const double n = make(mu, hit || end ? 0.0 : target);
    const int side = n < target ? -1 : 1;
    if (side == last_side) (side < 0 ? weight_hi : weight_lo) *= 0.5;
    else weight_lo = weight_hi = 1;
    last_side = side;
  }
  if (!best || std::abs(best->porosity - target) > kPorosityTolerance) {
    // The closest of every trial, also those given up once clearly outside the tolerance.
    double closest = best ? best->porosity : std::numeric_limits<double>::quiet_NaN();
    for (const auto& point : curve.points)
      if (!(std::abs(closest - target) <= std::abs(point.second - target))) closest = point.second;
    throw SimulationError(state_field(sp) + ": " + state_name(sp) + as_porosity + " was not reached within " +
                          fmt(kPorosityTolerance) + " in " + std::to_string(made_count) +
                          " preparations (closest: porosity " + fmt(closest) +
                          "); the porosity scatters with the preparation friction on so few grains: use more "
                          "particles or another target");
  }
  if (const auto d = curve.at(kDensestFriction), l = curve.at(kLoosestFriction); d && l) {
    best->densest = *d;
    best->loosest = *l;
  }
  best->preparations = made_count;
  best->steps = cost.growth_steps + cost.consolidation_steps;
  return std::move(*best);
}

double typical_densest_porosity(const TestRequest& request) {
  return kTypicalDensestPorosity + typical_offset(request);
}

PreparationKnown known_preparation(const TestRequest& request, SpecimenCache* cache, bool look_for_specimen) {
  if (!cache) return PreparationKnown::nothing;
  if (look_for_specimen && cache->holds(specimen_key(request))) return PreparationKnown::specimen;
  const auto& sp = request.specimen;
  if (sp.preparation_friction) return PreparationKnown::nothing;
  const FrictionCurve curve = cache->find_curve(grain_set_key(request));
  const auto densest = curve.at(kDensestFriction), loosest = curve.at(kLoosestFriction);
  const bool range_known = densest && loosest;
  if (sp.state == StateMeasure::relative_density && !range_known) return PreparationKnown::nothing;
  const double target = range_known ? target_porosity(sp, {*densest, *loosest}) : sp.porosity;
  if (const auto hit = known_hit(curve, target))  // that friction, made once (an end: as the end)
    return *hit == kDensestFriction   ? PreparationKnown::densest_end
           : *hit == kLoosestFriction ? PreparationKnown::loosest_end
                                      : PreparationKnown::friction;
  return sp.state == StateMeasure::relative_density ? PreparationKnown::range : PreparationKnown::nothing;
}

PreparationPlan::PreparationPlan(SpecimenCache* cache) : cache_(cache) {}

PreparationKnown PreparationPlan::next(const TestRequest& request) {
  if (!cache_) return PreparationKnown::nothing;  // each test prepares its own (a Slurm job)
  const bool range_first = needs_range(request.specimen);
  std::string key = specimen_key(request), set = grain_set_key(request);
  const std::size_t index = count_++;
  provider_.reset();
  PreparationKnown known = known_preparation(request, cache_);
  const auto same_specimen = specimens_.find(key);
  const auto same_range = ranges_.find(set);
  if (known != PreparationKnown::specimen && same_specimen != specimens_.end()) {
    known = PreparationKnown::specimen;
    provider_ = same_specimen->second;
  } else if (known == PreparationKnown::nothing && range_first && same_range != ranges_.end()) {
    known = PreparationKnown::range;
    provider_ = same_range->second;
  }
  specimens_.emplace(std::move(key), index);  // the first test of the key prepares it
  if (range_first) ranges_.emplace(std::move(set), index);
  return known;
}

std::shared_ptr<const SpecimenState> obtain_specimen(const TestRequest& request, SpecimenCache* cache,
                                                     const PreparationHooks& hooks, SpecimenReport& report) {
  const std::string key = specimen_key(request);
  const auto& sp = request.specimen;
  if (cache) {
    if (auto found = cache->find(key)) {
      report.reused = true;
      cache->count_restored();
      return found;
    }
  }
  // One worker prepares a specimen; another asking for it meanwhile waits and restores it.
  std::optional<SpecimenCache::Claim> preparing;
  if (cache) {
    preparing.emplace(*cache, key, hooks.poll, longest_wait(request));
    if (auto found = cache->find(key)) {  // made while this one waited (or since it looked)
      report.reused = true;
      cache->count_restored();
      return found;
    }
  }
  std::shared_ptr<const SpecimenState> made;
  if (sp.preparation_friction) {
    made = std::make_shared<const SpecimenState>(make_fixed(request, *sp.preparation_friction, hooks, report.cost));
  } else {
    made = std::make_shared<const SpecimenState>(search_friction(request, cache, hooks, report.cost));
  }
  if (cache) {
    cache->keep(key, made);
    cache->count_prepared();
  }
  return made;
}

}  // namespace vgl::lab

namespace vgl::lab {

json state_summary(const TestRequest& request, const SpecimenState& s, bool reused) {
  const auto& sp = request.specimen;
  const auto e = [](double n) { return n / (1 - n); };
  json j = {{"measure", name_of(sp.state)},
            {"porosity", s.porosity},
            {"void_ratio", e(s.porosity)},
            {"preparation_friction", s.preparation_friction},
            {"preparation_friction_given", sp.preparation_friction.has_value()},
            {"preparations", s.preparations},
            {"reused", reused}};
  if (s.loosest > s.densest) {
    const PorosityRange r{s.densest, s.loosest};
    j["porosity_densest"] = r.densest;
    j["porosity_loosest"] = r.loosest;
    j["e_min"] = r.e_min();
    j["e_max"] = r.e_max();
    j["relative_density"] = (r.e_max() - e(s.porosity)) / (r.e_max() - r.e_min());
    j["porosity_target"] = target_porosity(sp, r);
  } else {
    j["relative_density"] = nullptr;
    j["porosity_target"] = sp.porosity;
  }
  switch (sp.state) {
    case StateMeasure::porosity: j["target"] = sp.porosity; break;
    case StateMeasure::void_ratio: j["target"] = sp.void_ratio; break;
    case StateMeasure::relative_density: j["target"] = sp.relative_density; break;
  }
  j["porosity_error"] = s.porosity - j["porosity_target"].get<double>();
  j["tolerance"] = sp.preparation_friction ? json(nullptr) : json(kPorosityTolerance);
  return j;
}

PackingState packing_state(const engine::Grains& g, const engine::PairList& p) {
  PackingState s;
  const std::size_t n = g.size();
  std::vector<int> contacts(n, 0);
  std::size_t c = 0;
  double phi[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  for (std::size_t k = 0; k < p.size(); ++k) {
    if (!p.active[k]) continue;
    const std::uint32_t i = p.i[k], j = p.j[k];
    const engine::Vec3 d = g.position[j] - g.position[i];
    const double len = engine::norm(d);
    if (len <= 0) continue;
    const double v[3] = {d.x / len, d.y / len, d.z / len};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) phi[a][b] += v[a] * v[b];
    ++contacts[i];
    ++contacts[j];
    ++c;
  }
  if (n == 0) return s;
  std::size_t n0 = 0, n1 = 0;
  for (int k : contacts) n0 += k == 0, n1 += k == 1;
  s.coordination = 2.0 * static_cast<double>(c) / static_cast<double>(n);
  const double stable = static_cast<double>(n - n0 - n1);
  s.mechanical_coordination = stable > 0 ? (2.0 * static_cast<double>(c) - static_cast<double>(n1)) / stable : 0;
  if (c == 0) return s;
  double dev2 = 0;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) s.fabric[a][b] = phi[a][b] / static_cast<double>(c);
  const double third = (s.fabric[0][0] + s.fabric[1][1] + s.fabric[2][2]) / 3;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      const double d = s.fabric[a][b] - (a == b ? third : 0);
      dev2 += d * d;
    }
  s.fabric_anisotropy = std::copysign(std::sqrt(1.5 * dev2), s.fabric[2][2] - third);
  return s;
}

json to_json(const PackingState& s) {
  json f = json::array();
  for (const auto& row : s.fabric) f.push_back({row[0], row[1], row[2]});
  return {{"coordination", s.coordination},
          {"mechanical_coordination", s.mechanical_coordination},
          {"fabric_tensor", f},
          {"fabric_anisotropy", s.fabric_anisotropy}};
}

}  // namespace vgl::lab
