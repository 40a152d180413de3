#pragma once
// `vgl sweep SPEC.json --vary FIELD=start:stop:count --vary FIELD=a,b,c ...`: the product of
// the values over the request, run here, submitted to a server, or written as a Slurm job array.
#include <CLI/CLI.hpp>

namespace vgl::cli {

void add_sweep_command(CLI::App& app, int& exit_code);

}  // namespace vgl::cli
