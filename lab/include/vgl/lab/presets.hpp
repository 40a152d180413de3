#pragma once
// Ready test requests: presets/*.json, one file each, {"name", "description", "request"}.
// The list is the folder; every preset is validated with parse_request when loaded.
#include <nlohmann/json.hpp>

#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace vgl::lab {

struct Preset {
  std::string name;         // the file's stem: presets/quick.json is "quick"
  std::string description;  // what the test shows, in a sentence or two
  nlohmann::json request;   // a TestRequest body as the user wrote it (parse_request resolves it)
};

// A preset folder or file that cannot be used; the message names the file and what is wrong.
struct PresetError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Every presets/*.json in dir, sorted by name. Throws PresetError naming the file of the first
// broken preset (not JSON, wrong keys, or a request that parse_request refuses).
std::vector<Preset> load_presets(const std::filesystem::path& dir);

// The preset of that name, or nullptr.
const Preset* find_preset(const std::vector<Preset>& presets, std::string_view name);

// A folder of the data vgl ships (presets, web): $env_var if set; else, beside this program,
// <prefix>/share/vgl/<name> (an installed bin/vgl) or <source>/<name> (build/bin/vgl in the
// source tree), the first that exists; else ./<name>.
std::filesystem::path shipped_data_dir(std::string_view name, const char* env_var);

// shipped_data_dir("presets", "VGL_PRESETS_DIR").
std::filesystem::path default_presets_dir();

// A preset file wraps a request ({"name", "description", "request"}); anything else is the
// request itself. `vgl run` and `vgl validate` accept both.
inline const nlohmann::json& request_in(const nlohmann::json& body) {
  if (body.is_object() && body.contains("request") && body.contains("description")) return body["request"];
  return body;
}

}  // namespace vgl::lab
