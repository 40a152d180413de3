// libFuzzer target: bytes as a request body or file, through the JSON reader (depth and number
// limits), the request parser and the estimate, as POST /api/tests and `vgl validate` take them.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "vgl/lab/json_text.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/server/estimate.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto read = vgl::lab::parse_json_text(text);
  if (!read.ok()) return 0;
  const auto parsed = vgl::lab::parse_request(vgl::lab::request_in(read.value));
  (void)vgl::lab::to_json(parsed.errors).dump();
  for (const auto& test : parsed.tests) {
    (void)vgl::lab::to_json(test).dump();
    (void)vgl::server::estimate_run(test);
  }
  return 0;
}
