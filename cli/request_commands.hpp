#pragma once
// `vgl validate` and `vgl presets`: the request contract on the command line.
#include <CLI/CLI.hpp>

namespace vgl::cli {

// Adds the subcommands to app; a command that fails sets exit_code (1) after printing why.
void add_request_commands(CLI::App& app, int& exit_code);

}  // namespace vgl::cli
