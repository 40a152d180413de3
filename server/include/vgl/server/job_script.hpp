#pragma once
// What a batch script that runs vgl needs: the path of this program and shell quoting. Used by
// the Slurm executor's job scripts and by `vgl sweep --slurm-array`.
#include <filesystem>
#include <string>

namespace vgl::server {

// This program's own path (the jobs run the same vgl), or "vgl" where /proc cannot tell.
inline std::string this_program() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("vgl") : exe.string();
}

// s in single quotes for /bin/sh, embedded quotes escaped.
inline std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

}  // namespace vgl::server
