#pragma once
#include <string>

#include "exit_codes.hpp"

namespace vgl::cli {

// `vgl run SPEC.json --out DIR`: runs the test (or the series) and writes curve.csv,
// result.json and the snapshots as VTK files. Returns the process exit code.
int run_tests(const std::string& spec_path, const std::string& out_dir, int threads, bool quiet);

}  // namespace vgl::cli
