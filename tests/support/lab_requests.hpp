#pragma once
// Requests the server suites submit: the quick preset, and a slower one that keeps a worker
// busy for a while (for cancel, restart and load tests).
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

namespace vgl::test {

inline nlohmann::json quick_request() {
  const std::filesystem::path preset = std::filesystem::path(VGL_SOURCE_DIR) / "presets" / "quick.json";
  std::ifstream in(preset);
  return nlohmann::json::parse(in).at("request");
}

// The quick preset with more grains and strain. On one engine thread (AMD EPYC, 2 shared
// cores; 2026-12-25, `vgl run`): 2000 grains to 10% take about 2.7 s, 4000 to 15% 4.5 s,
// 5000 to 15% 5.9 s (about half a minute in 2026-12-14's build).
inline nlohmann::json slow_request(int particles = 5000, double max_axial_strain = 0.15) {
  auto r = quick_request();
  r["name"] = "slow";
  r["specimen"]["particles"] = particles;
  r["test"]["loading"]["max_axial_strain"] = max_axial_strain;
  return r;
}

}  // namespace vgl::test
