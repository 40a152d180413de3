#pragma once
// Request bodies and files read as JSON with two limits checked before the value is used:
// the nesting depth (a deeply nested document exhausts the stack of anything that recurses
// over it, a dump or a copy) and numbers a double can hold (1e999 is valid JSON but no
// number the lab can use). Faults name where they are, never echo the document.
#include <nlohmann/json.hpp>

#include <cstddef>
#include <string>
#include <string_view>

namespace vgl::lab {

inline constexpr int kMaxJsonDepth = 64;

struct JsonText {
  enum class Fault { none, syntax, depth, number };
  nlohmann::json value;  // null unless ok()
  Fault fault = Fault::none;
  std::string path;      // where, in request words: "specimen.porosity", "test.confining_pressure_pa[3]"
  std::string message;   // what is wrong, with the limit
  std::size_t byte = 0;  // offset of the fault in the text
  bool ok() const { return fault == Fault::none; }
};

JsonText parse_json_text(std::string_view text, int max_depth = kMaxJsonDepth);

// s cut to at most n bytes with "..." where it was cut, for a message that quotes what it
// received. The cut falls at a character's first byte, never inside a UTF-8 sequence: a message
// with half a character is no longer UTF-8, and a JSON writer refuses it.
std::string clipped(std::string_view s, std::size_t n);

}  // namespace vgl::lab
