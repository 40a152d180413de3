#pragma once
// TEMPORARY placeholder for the presets module of branch `request` (vgl::lab::load_presets);
// delete when it lands. Reads every *.json under dir.
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace vgl::lab {

struct Preset {
  std::string name;
  std::string description;
  nlohmann::json request;
};

inline std::vector<Preset> load_presets(const std::string& dir) {
  std::vector<Preset> out;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.path().extension() != ".json") continue;
    std::ifstream in(entry.path());
    auto j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded()) continue;
    out.push_back({entry.path().stem().string(), j.value("name", ""), j});
  }
  std::sort(out.begin(), out.end(), [](const Preset& a, const Preset& b) { return a.name < b.name; });
  return out;
}

inline std::string default_presets_dir() { return "presets"; }

}  // namespace vgl::lab
