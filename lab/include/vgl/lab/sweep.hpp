#pragma once
// Parameter sweeps: one request and the values some of its fields take; the sweep is the
// product of those values, one test each (the first field varies slowest). Used by
// `vgl sweep`, POST /api/sweeps and the Slurm job arrays.
#include <nlohmann/json.hpp>

#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace vgl::lab {

struct SweepAxis {
  std::string path;                  // a request field, dotted: "material.friction"
  std::vector<nlohmann::json> values;
};

// A sweep that cannot be made; the message names the field and what is wrong.
struct SweepError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

inline constexpr std::size_t kMaxSweepTests = 10000;

// "material.friction=0.3:0.7:5" (start:stop:count, both ends included) or
// "test.confining_pressure_pa=100e3,200e3,400e3" (a list; numbers, or words such as drained).
SweepAxis parse_vary(std::string_view text);
// {"path": P, "values": [...]} or {"path": P, "range": [start, stop, count]}.
SweepAxis sweep_axis_from_json(const nlohmann::json& j);
nlohmann::json to_json(const SweepAxis& axis);

struct SweepTest {
  nlohmann::json request;      // the base request with this test's values set (and its name)
  nlohmann::json values;       // {"material.friction": 0.4, ...}
  std::string label;           // "friction=0.4, confining_pressure_pa=2e+05"
};

// The product of the axes' values over the request. Throws SweepError: no axis, an empty
// axis, a path through a non-object, more than kMaxSweepTests tests.
std::vector<SweepTest> expand_sweep(const nlohmann::json& request, const std::vector<SweepAxis>& axes);

}  // namespace vgl::lab
