#pragma once
// Runs a shell command (the built vgl binary) and returns what it printed on stdout.
#include <catch2/catch.hpp>

#include <array>
#include <cstdio>
#include <string>

namespace vgl::test {

inline std::string run_command(const std::string& cmd, int& status) {
  std::string out;
  FILE* pipe = popen(cmd.c_str(), "r");
  REQUIRE(pipe != nullptr);
  std::array<char, 256> buf{};
  while (fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  status = pclose(pipe);
  return out;
}

}  // namespace vgl::test
