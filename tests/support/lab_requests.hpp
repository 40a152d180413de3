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
  if (in) return nlohmann::json::parse(in);
  // Until presets/ lands (branch request): a small request of the same spirit.
  return {{"name", "quick"}, {"specimen", {{"particles", 400}}}};
}

// Runs for several seconds on one engine thread. Tuned to the placeholder engine (particles /
// 2000 s); retune when the real engine lands.
inline nlohmann::json slow_request(int particles = 20000) {
  auto r = quick_request();
  r["name"] = "slow";
  r["specimen"]["particles"] = particles;
  return r;
}

}  // namespace vgl::test
