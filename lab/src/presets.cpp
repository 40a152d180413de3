#include "vgl/lab/presets.hpp"

#include <algorithm>
#include <cstdlib>
#include <fstream>

#include "vgl/lab/request.hpp"

namespace vgl::lab {
namespace {

Preset read_preset(const std::filesystem::path& file) {
  const auto fail = [&](const std::string& what) { return PresetError("preset " + file.string() + ": " + what); };
  std::ifstream in(file);
  if (!in) throw fail("cannot be read");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw fail(std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw fail("must be an object {\"name\", \"description\", \"request\"}");
  for (const auto& [key, value] : j.items())
    if (key != "name" && key != "description" && key != "request")
      throw fail("unknown key \"" + key + "\"; a preset has name, description and request");
  for (const char* key : {"name", "description"})
    if (!j.contains(key) || !j[key].is_string() || j[key].get_ref<const std::string&>().empty())
      throw fail(std::string("needs a non-empty string \"") + key + "\"");
  if (!j.contains("request") || !j["request"].is_object()) throw fail("needs an object \"request\"");

  Preset p{j["name"].get<std::string>(), j["description"].get<std::string>(), j["request"]};
  if (p.name != file.stem().string())
    throw fail("name \"" + p.name + "\" must be the file's name without .json (\"" + file.stem().string() + "\")");
  const ParsedRequest parsed = parse_request(p.request);
  if (!parsed.ok()) {
    std::string message = "the request is refused:";
    for (const auto& e : parsed.errors) message += "\n  " + e.path + ": " + e.message;
    throw fail(message);
  }
  return p;
}

}  // namespace

std::vector<Preset> load_presets(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw PresetError("preset folder " + dir.string() + " does not exist (set VGL_PRESETS_DIR)");
  std::vector<Preset> presets;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (entry.is_regular_file() && entry.path().extension() == ".json") presets.push_back(read_preset(entry.path()));
  std::sort(presets.begin(), presets.end(), [](const Preset& a, const Preset& b) { return a.name < b.name; });
  return presets;
}

const Preset* find_preset(const std::vector<Preset>& presets, std::string_view name) {
  const auto it = std::find_if(presets.begin(), presets.end(), [&](const Preset& p) { return p.name == name; });
  return it == presets.end() ? nullptr : &*it;
}

std::filesystem::path shipped_data_dir(std::string_view name, const char* env_var) {
  if (const char* env = std::getenv(env_var); env && *env) return env;
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto bin = exe.parent_path();
    for (const auto& candidate : {bin / ".." / "share" / "vgl" / name, bin / ".." / ".." / name})
      if (std::filesystem::is_directory(candidate, ec)) return candidate.lexically_normal();
  }
  return std::filesystem::path(name);
}

std::filesystem::path default_presets_dir() { return shipped_data_dir("presets", "VGL_PRESETS_DIR"); }

}  // namespace vgl::lab
