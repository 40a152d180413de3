#include "render_command.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "exit_codes.hpp"
#include "vgl/lab/snapshot.hpp"
#include "vgl/render/render.hpp"

namespace vgl::cli {

namespace fs = std::filesystem;

namespace {

// A request that cannot be drawn (unknown field, no such snapshot, not a result folder): exit 2.
struct BadUsage : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct RenderArgs {
  std::string source, out, field = "displacement", view = "perspective";
  int snapshot = -1;  // -1: the last
  bool all = false;
  int width = 1024, height = 768;
};

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + p.string());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The state files of a result folder, in snapshot order (from result.json; else the folder).
std::vector<std::pair<int, fs::path>> state_files(const fs::path& source) {
  std::vector<std::pair<int, fs::path>> out;
  if (fs::is_regular_file(source)) {
    out.emplace_back(lab::decode_snapshot(read_file(source)).index, source);
    return out;
  }
  const fs::path result = source / "result.json";
  if (!fs::exists(result))
    throw BadUsage(source.string() + " is not a `vgl run` result folder (no result.json)");
  const auto j = nlohmann::json::parse(read_file(result));
  for (const auto& s : j.value("snapshots", nlohmann::json::array()))
    if (s.contains("state")) out.emplace_back(s.at("index").get<int>(), source / s.at("state").get<std::string>());
  if (out.empty())
    throw BadUsage(result.string() +
                   " lists no snapshot state (a result of an older vgl, or a test without snapshots)");
  return out;
}

int run_render(const RenderArgs& a) {
  const auto field = render::field_named(a.field);
  const auto view = render::view_named(a.view);
  if (!field) throw BadUsage("--field: unknown field '" + a.field + "'");
  if (!view) throw BadUsage("--view: unknown view '" + a.view + "'");
  render::RenderOptions o;
  o.field = *field;
  o.view = *view;
  o.width = a.width;
  o.height = a.height;
  auto files = state_files(a.source);
  if (!a.all) {
    if (a.snapshot < 0) {
      files = {files.back()};
    } else {
      const auto it = std::find_if(files.begin(), files.end(), [&](const auto& f) { return f.first == a.snapshot; });
      if (it == files.end())
        throw BadUsage("--snapshot: " + a.source + " has no snapshot " + std::to_string(a.snapshot) +
                                 " (it has 0 to " + std::to_string(files.back().first) + ")");
      files = {*it};
    }
  }
  if (a.all) fs::create_directories(a.out);
  for (const auto& [index, path] : files) {
    const lab::Snapshot s = lab::decode_snapshot(read_file(path));
    const fs::path out = a.all ? fs::path(a.out) / ("snapshot-" + std::to_string(index) + "-" + a.field + "-" +
                                                   a.view + ".png")
                               : fs::path(a.out);
    std::ofstream f(out, std::ios::binary);
    if (!f) throw std::runtime_error("cannot write " + out.string());
    f << render::encode_png(render::render(s, o));
    std::cerr << "vgl render: " << out.string() << '\n';
  }
  return kExitDone;
}

}  // namespace

void add_render_command(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<RenderArgs>();
  auto* cmd = app.add_subcommand("render", "Render snapshots of a `vgl run` result to PNG (off-screen)");
  cmd->add_option("result", args->source, "Result folder of `vgl run` (or one snapshot .vgls file)")
      ->required()
      ->check(CLI::ExistingPath);
  cmd->add_option("-o,--out", args->out, "PNG file (with --all: a folder)")->required();
  auto* one = cmd->add_option("--snapshot", args->snapshot, "Snapshot index (default: the last)");
  cmd->add_flag("--all", args->all, "Every snapshot, into the folder -o names")->excludes(one);
  std::string fields, views;
  for (const auto& f : render::fields()) fields += (fields.empty() ? "" : ", ") + std::string(f.name);
  for (const auto& v : render::views()) views += (views.empty() ? "" : ", ") + std::string(v.name);
  cmd->add_option("--field", args->field, "Colour by: " + fields)->capture_default_str();
  cmd->add_option("--view", args->view, "Camera: " + views)->capture_default_str();
  const auto size = CLI::Range(render::kMinSize, render::kMaxSize);
  cmd->add_option("--width", args->width, "Pixels")->check(size)->capture_default_str();
  cmd->add_option("--height", args->height, "Pixels")->check(size)->capture_default_str();
  cmd->callback([args, &exit_code] {
    try {
      exit_code = run_render(*args);
    } catch (const BadUsage& e) {
      std::cerr << "vgl render: " << e.what() << '\n';
      exit_code = kExitBadRequest;
    } catch (const lab::SnapshotFormatError& e) {
      std::cerr << "vgl render: " << e.what() << '\n';
      exit_code = kExitBadRequest;
    } catch (const std::exception& e) {  // no OpenGL context or font, a file that cannot be written
      std::cerr << "vgl render: " << e.what() << '\n';
      exit_code = kExitFailed;
    }
  });
}

}  // namespace vgl::cli
