#pragma once
#include <nlohmann/json.hpp>

#include <string>

#include "exit_codes.hpp"
#include "vgl/lab/specimen.hpp"

namespace vgl::cli {

// `vgl run SPEC.json --out DIR`: runs the test (or the series) and writes curve.csv,
// result.json, snapshots/ (binary state .vgls and VTK XML .vtu) and snapshots.pvd. With a
// progress_file, the latest progress is kept there as JSON ({"phase", "progress", "eta_s",
// "records"}). Returns the exit code.
// specimen_cache: a folder for prepared specimens (empty: kept in memory for this run only).
int run_tests(const std::string& spec_path, const std::string& out_dir, int threads, bool quiet,
              const std::string& progress_file = {}, const std::string& specimen_cache = {});

// The same for a request already read (a preset file's body or the request itself).
int run_body(const nlohmann::json& body, const std::string& out_dir, int threads, bool quiet,
             const std::string& progress_file = {}, const std::string& specimen_cache = {});
// ... with a cache the caller keeps (vgl sweep: its tests share their specimens); not null.
int run_body(const nlohmann::json& body, const std::string& out_dir, int threads, bool quiet,
             const std::string& progress_file, lab::SpecimenCache& cache);

}  // namespace vgl::cli
