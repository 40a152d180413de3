#include "request_commands.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <memory>

#include "vgl/lab/estimate.hpp"
#include "vgl/lab/json_text.hpp"
#include "vgl/lab/presets.hpp"
#include "exit_codes.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/specimen.hpp"

namespace vgl::cli {
namespace {

// Seconds for a line: whole seconds from 10 s, two figures below (a demo takes 0.3 s).
std::string seconds_text(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, s >= 10 ? "%.0f s" : "%.2g s", s);
  return buf;
}

// One line: the up-front estimate of a test's run time, per phase.
std::string estimate_line(const lab::TestRequest& t, int threads, lab::SpecimenCache* cache) {
  const auto known = lab::known_preparation(t, cache);
  const auto e = lab::estimate_run(t, threads, true, known);
  const bool end = known == lab::PreparationKnown::densest_end || known == lab::PreparationKnown::loosest_end;
  // The span it may take (a cyclic test's "at most" says its own).
  const std::string span =
      e.upper_bound ? "" : " (likely " + seconds_text(e.seconds_least) + " to " + seconds_text(e.seconds_most) + ")";
  char buf[520];
  std::snprintf(buf, sizeof buf,
                "estimated %s%s%s on %d thread%s: preparation %s, fluid setup %s, shearing %s "
                "(%.3g steps at dt %.3g s)%s%s",
                e.upper_bound ? "at most " : "", seconds_text(e.seconds).c_str(), span.c_str(), threads,
                threads == 1 ? "" : "s",
                seconds_text(e.preparation.seconds).c_str(), seconds_text(e.b_check.seconds).c_str(),
                seconds_text(e.shearing.seconds).c_str(), e.shearing.steps, e.time_step_s,
                e.upper_bound ? "; it stops earlier where the specimen liquefies" : "",
                known == lab::PreparationKnown::specimen ? "; the specimen is in the cache"
                : known == lab::PreparationKnown::friction || end ? "; the cache knows its preparation friction"
                : known == lab::PreparationKnown::range    ? "; the cache holds its e_min and e_max"
                                                           : "");
  return buf;
}

// Reads and checks one request file; prints errors (stderr) or the resolved request (stdout),
// or with `estimate` each test's estimate (lab/estimate.hpp) as JSON.
// specimen_cache: a vgl run --specimen-cache folder; the estimates leave out what it holds.
int validate(const std::string& file, int threads, bool estimate, const std::string& specimen_cache) {
  std::string text;
  if (file == "-") {
    text.assign(std::istreambuf_iterator<char>(std::cin), {});
  } else {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
      std::cerr << file << ": cannot be read\n";
      return kExitBadRequest;
    }
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  const lab::JsonText read = lab::parse_json_text(text);
  if (!read.ok()) {
    std::cerr << file << ": not valid JSON (byte " << read.byte << "): " << (read.path.empty() ? "" : read.path + ": ")
              << read.message << '\n';
    return kExitBadRequest;
  }
  const nlohmann::json& body = read.value;
  const auto parsed = lab::parse_request(lab::request_in(body));
  const auto where = [](const lab::ValidationError& e) { return e.path.empty() ? std::string("request") : e.path; };
  for (const auto& e : parsed.errors) std::cerr << where(e) << ": " << e.message << '\n';
  for (const auto& n : parsed.notes) std::cerr << "note: " << where(n) << ": " << n.message << '\n';
  if (!parsed.ok()) {
    std::cerr << file << ": " << parsed.errors.size() << (parsed.errors.size() == 1 ? " error" : " errors") << '\n';
    return kExitBadRequest;
  }
  std::unique_ptr<lab::SpecimenCache> cache;
  if (!specimen_cache.empty()) {
    std::error_code ec;
    if (std::filesystem::is_directory(specimen_cache, ec))
      cache = std::make_unique<lab::SpecimenCache>(specimen_cache);
    else if (std::filesystem::exists(specimen_cache, ec))
      std::cerr << "note: --specimen-cache " << specimen_cache << " is not a folder: nothing is reused\n";
    else
      std::cerr << "note: --specimen-cache " << specimen_cache << " does not exist yet: nothing is reused\n";
  }
  const auto shown = [&](const lab::TestRequest& t) {
    return estimate ? lab::to_json(lab::estimate_run(t, threads, true, lab::known_preparation(t, cache.get())))
                    : lab::to_json(t);
  };
  if (parsed.is_series) {
    nlohmann::json all = nlohmann::json::array();
    for (const auto& t : parsed.tests) all.push_back(shown(t));
    std::cout << all.dump(2) << '\n';
    std::cerr << file << ": valid, a series of " << parsed.tests.size() << " tests:";
    for (const auto& t : parsed.tests) std::cerr << "\n  " << t.name << ": " << estimate_line(t, threads, cache.get());
    std::cerr << '\n';
  } else {
    std::cout << shown(parsed.tests.front()).dump(2) << '\n';
    std::cerr << file << ": valid, one test; " << estimate_line(parsed.tests.front(), threads, cache.get()) << '\n';
  }
  return kExitDone;
}

int presets(const std::string& dir, const std::string& name) {
  try {
    const auto all = lab::load_presets(dir.empty() ? lab::default_presets_dir() : std::filesystem::path(dir));
    if (name.empty()) {
      std::size_t width = 0;
      for (const auto& p : all) width = std::max(width, p.name.size());
      for (const auto& p : all)
        std::cout << p.name << std::string(width + 2 - p.name.size(), ' ') << p.description << '\n';
      return kExitDone;
    }
    if (const auto* p = lab::find_preset(all, name)) {
      std::cout << p->request.dump(2) << '\n';
      return kExitDone;
    }
    std::cerr << "no preset \"" << name << "\"; presets:";
    for (const auto& p : all) std::cerr << ' ' << p.name;
    std::cerr << '\n';
  } catch (const lab::PresetError& e) {
    std::cerr << e.what() << '\n';
  }
  return kExitBadRequest;
}

}  // namespace

void add_request_commands(CLI::App& app, int& exit_code) {
  auto file = std::make_shared<std::string>();
  auto* validate_cmd = app.add_subcommand(
      "validate", "Check a test request: every error with its field path, or the resolved request (- reads stdin)");
  validate_cmd->add_option("SPEC.json", *file, "The request file")->required();
  auto threads = std::make_shared<int>(1);
  auto estimate = std::make_shared<bool>(false);
  validate_cmd->add_option("--threads", *threads, "Engine threads the estimate is for (as vgl run --threads)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  validate_cmd->add_flag("--estimate", *estimate, "Print each test's run-time estimate (JSON, per phase), not the request");
  auto specimen_cache = std::make_shared<std::string>();
  validate_cmd->add_option("--specimen-cache", *specimen_cache,
                           "A vgl run --specimen-cache folder: the estimate leaves out the preparation it holds");
  validate_cmd->callback([file, threads, estimate, specimen_cache, &exit_code] {
    exit_code = validate(*file, *threads, *estimate, *specimen_cache);
  });

  auto name = std::make_shared<std::string>();
  auto dir = std::make_shared<std::string>();
  auto* presets_cmd =
      app.add_subcommand("presets", "List the ready test requests (one line each), or print one's request");
  presets_cmd->add_option("NAME", *name, "The preset whose request to print");
  presets_cmd->add_option("--dir", *dir, "Preset folder (default: $VGL_PRESETS_DIR, else the presets installed with vgl)");
  presets_cmd->callback([name, dir, &exit_code] { exit_code = presets(*dir, *name); });
}

}  // namespace vgl::cli
