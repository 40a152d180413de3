#include "run_command.hpp"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include <unistd.h>

#include "vgl/lab/json_text.hpp"
#include "vgl/lab/output.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/snapshot.hpp"
#include "vgl/lab/specimen.hpp"
#include "vgl/version.hpp"

namespace vgl::cli {

namespace fs = std::filesystem;

namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

// Streams records to curve.csv, snapshots to state and VTK XML files, progress to a bar on stderr.
class FileSink : public lab::TestSink {
 public:
  FileSink(const fs::path& dir, std::string label, bool quiet, fs::path progress_file)
      : dir_(dir), label_(std::move(label)), quiet_(quiet), progress_file_(std::move(progress_file)) {
    fs::create_directories(dir_ / "snapshots");
    curve_.open(dir_ / "curve.csv");
    if (!curve_) throw std::runtime_error("cannot create " + (dir_ / "curve.csv").string());
    curve_ << lab::curve_csv_header();
  }
  void on_record(const lab::TriaxialRecord& r) override {
    curve_ << lab::curve_csv_row(r);
    curve_.flush();
    ++records_;
  }
  void on_progress(const lab::Progress& p) override {
    if (!progress_file_.empty()) write_progress(p);
    if (quiet_) return;
    const auto now = std::chrono::steady_clock::now();
    if (p.phase == last_phase_ && now - last_draw_ < std::chrono::milliseconds(200) && p.fraction < 1) return;
    last_draw_ = now;
    last_phase_ = p.phase;
    const int width = 30, filled = static_cast<int>(p.fraction * width);
    std::fprintf(stderr, "\r%s [%s%s] %5.1f%% %-13s ETA %5.0f s ", label_.c_str(), std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), 100 * p.fraction, p.phase.c_str(), p.eta_s);
    if (p.fraction >= 1) std::fprintf(stderr, "\n");
  }
  // Each snapshot: its binary state (what `vgl render` reads), made into VTK XML files for
  // ParaView (grains, contacts, walls) and a .pvd series that opens them all in one step.
  void on_snapshot(const lab::Snapshot& taken) override {
    const std::string state = lab::encode_snapshot(taken);
    const lab::Snapshot s = lab::decode_snapshot(state);  // the files hold what the state holds
    const std::string stem = "snapshots/snapshot-" + std::to_string(s.index);
    std::ofstream(dir_ / (stem + ".vgls"), std::ios::binary) << state;
    nlohmann::json vtu = nlohmann::json::object();
    for (lab::VtkPart part : {lab::VtkPart::grains, lab::VtkPart::contacts, lab::VtkPart::walls}) {
      const std::string file = stem + "-" + std::string(lab::name_of(part)) + ".vtu";
      std::ofstream(dir_ / file, std::ios::binary) << lab::to_vtu(s, part);
      pvd_.push_back({s.axial_strain, part, file});
      vtu[std::string(lab::name_of(part))] = file;
    }
    std::ofstream(dir_ / "snapshots.pvd") << lab::to_pvd(pvd_);
    snapshots_.push_back({{"index", s.index},
                          {"axial_strain", s.axial_strain},
                          {"stage", s.stage},
                          {"state", stem + ".vgls"},
                          {"vtu", vtu}});
  }
  bool cancelled() const override { return g_interrupted.load(); }

  // The progress for whoever follows this run from outside (a server following a cluster job):
  // a small JSON file replaced whole (write, then rename), at most a few times a second.
  void write_progress(const lab::Progress& p) {
    const auto now = std::chrono::steady_clock::now();
    if (p.phase == progress_phase_ && now - progress_written_ < std::chrono::milliseconds(300) && p.fraction < 1)
      return;
    progress_written_ = now;
    progress_phase_ = p.phase;
    const fs::path tmp = progress_file_.string() + ".tmp";
    std::ofstream(tmp) << nlohmann::json{{"phase", p.phase}, {"progress", p.fraction}, {"eta_s", p.eta_s},
                                         {"records", records_}, {"test", label_}}
                              .dump()
                       << '\n';
    std::error_code ec;
    fs::rename(tmp, progress_file_, ec);
  }

  nlohmann::json snapshots_ = nlohmann::json::array();
  std::size_t records_ = 0;

 private:
  fs::path dir_;
  std::string label_;
  bool quiet_;
  fs::path progress_file_;
  std::string progress_phase_;
  std::chrono::steady_clock::time_point progress_written_{};
  std::ofstream curve_;
  std::vector<lab::PvdEntry> pvd_;
  std::string last_phase_;
  std::chrono::steady_clock::time_point last_draw_{};
};

void write_json(const fs::path& file, const nlohmann::json& j) { std::ofstream(file) << j.dump(2) << '\n'; }

}  // namespace

int run_tests(const std::string& spec_path, const std::string& out_dir, int threads, bool quiet,
              const std::string& progress_file, const std::string& specimen_cache) {
  std::ifstream in(spec_path);
  if (!in) {
    std::cerr << "vgl run: cannot read " << spec_path << '\n';
    return kExitBadRequest;
  }
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const lab::JsonText read = lab::parse_json_text(text);
  if (!read.ok()) {
    std::cerr << "vgl run: " << spec_path << " is not usable JSON: " << (read.path.empty() ? "" : read.path + ": ")
              << read.message << '\n';
    return kExitBadRequest;
  }
  return run_body(read.value, out_dir, threads, quiet, progress_file, specimen_cache);
}

namespace {

// vgl run's body: the request checked, then the cache (shared: the caller's; else one of the
// folder, made only once the request is good), then every test.
int run_checked(const nlohmann::json& body, const std::string& out_dir, int threads, bool quiet,
                const std::string& progress_file, const std::string& specimen_cache, lab::SpecimenCache* shared) {
  const lab::ParsedRequest parsed = lab::parse_request(lab::request_in(body));
  if (!parsed.ok()) {
    for (const auto& e : parsed.errors) std::cerr << e.path << ": " << e.message << '\n';
    return kExitBadRequest;
  }
  // The output folder must be one: a file there would make every write below fail.
  std::error_code ec;
  if (fs::exists(out_dir, ec) && !fs::is_directory(out_dir, ec)) {
    std::cerr << "vgl run: --out " << out_dir << " exists and is not a folder; name a folder (it is created)\n";
    return kExitBadRequest;
  }
  std::unique_ptr<lab::SpecimenCache> own;
  if (!shared) {
    try {
      own = std::make_unique<lab::SpecimenCache>(specimen_cache);
    } catch (const std::exception& e) {
      std::cerr << "vgl run: --specimen-cache " << specimen_cache << ": " << e.what() << '\n';
      return kExitBadRequest;
    }
  }
  lab::SpecimenCache* const cache = shared ? shared : own.get();
  // A progress bar only where someone watches it: a log file gets none.
  quiet = quiet || !isatty(STDERR_FILENO);
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
  nlohmann::json series = nlohmann::json::array();
  int failures = 0;
  for (std::size_t k = 0; k < parsed.tests.size(); ++k) {
    const auto& req = parsed.tests[k];
    fs::path dir = out_dir;
    if (parsed.is_series) {
      std::ostringstream name;
      name << k << "-" << static_cast<long>(req.test.confining_pressure_pa / 1000 + 0.5) << "kPa";
      dir /= name.str();
    }
    const std::string label =
        parsed.is_series ? "test " + std::to_string(k + 1) + "/" + std::to_string(parsed.tests.size()) : "test";
    std::optional<FileSink> sink;
    try {
      sink.emplace(dir, label, quiet, progress_file);
    } catch (const std::exception& e) {
      std::cerr << "vgl run: cannot write the results in " << dir.string() << ": " << e.what() << '\n';
      return kExitFailed;
    }
    nlohmann::json result = {{"vgl_version", kVersion}, {"request", lab::to_json(req)}};
    try {
      const lab::TestResult r = lab::run_triaxial_reusing(req, *sink, threads, cache);
      result["status"] = "done";
      result["summary"] = r.summary;
      result["cost"] = r.cost;
      result["notes"] = r.notes;
    } catch (const lab::TestCancelled&) {
      result["status"] = "cancelled";
      ++failures;
    } catch (const std::exception& e) {
      result["status"] = "failed";
      result["error"] = e.what();
      std::cerr << "\nvgl run: " << label << " failed: " << e.what() << '\n';
      ++failures;
    }
    result["snapshots"] = sink->snapshots_;
    result["records"] = sink->records_;
    write_json(dir / "result.json", result);
    series.push_back({{"name", req.name},
                      {"confining_pressure_pa", req.test.confining_pressure_pa},
                      {"folder", fs::relative(dir, out_dir).string()},
                      {"status", result["status"]}});
    if (g_interrupted) break;
  }
  if (parsed.is_series) write_json(fs::path(out_dir) / "series.json", {{"tests", series}});
  if (!quiet) std::cerr << "vgl run: results in " << out_dir << '\n';
  return failures == 0 ? kExitDone : kExitFailed;
}

}  // namespace

int run_body(const nlohmann::json& body, const std::string& out_dir, int threads, bool quiet,
             const std::string& progress_file, const std::string& specimen_cache) {
  return run_checked(body, out_dir, threads, quiet, progress_file, specimen_cache, nullptr);
}

int run_body(const nlohmann::json& body, const std::string& out_dir, int threads, bool quiet,
             const std::string& progress_file, lab::SpecimenCache& cache) {
  return run_checked(body, out_dir, threads, quiet, progress_file, {}, &cache);
}

}  // namespace vgl::cli
