// Options and formatting shared by the subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace kt::app {

// --threads N: worker threads, 0 = all cores; negative values are rejected by the parser.
void AddThreadsOption(CLI::App* cmd, int* threads);

// -q,--quiet, `what` saying what it silences.
void AddQuietFlag(CLI::App* cmd, bool* quiet, const std::string& what);

// `v` with `decimals` digits after the point ("%.*f").
std::string Fixed(double v, int decimals);

}  // namespace kt::app
