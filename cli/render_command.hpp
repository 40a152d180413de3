#pragma once
#include <CLI/CLI.hpp>

namespace vgl::cli {

// `vgl render RESULT_DIR [--snapshot N | --all] [--field F] [--view V] [--width W --height H] -o OUT`:
// pictures of the snapshots `vgl run` wrote (RESULT_DIR may also be one .vgls state file).
void add_render_command(CLI::App& app, int& exit_code);

}  // namespace vgl::cli
