// Options and formatting shared by the subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace kt::app {

// --threads N: worker threads, 0 = all cores; negative values are rejected by the parser.
void AddThreadsOption(CLI::App* cmd, int* threads);

// -q,--quiet, `what` saying what it silences.
void AddQuietFlag(CLI::App* cmd, bool* quiet, const std::string& what);

// A session file, or a folder holding one as session.toml (replaced by that file's path); a
// folder without one is an error naming it.
CLI::Validator SessionFile();

// Validators of floating-point options. Each accepts only a finite number (NaN and infinity are
// rejected) in its range; the message names the bound with %g ("must be a finite number > 0,
// got '-1'"), and CLI11 prefixes the option's name.
CLI::Validator PositiveNumber();                    // > 0
CLI::Validator NonNegativeNumber();                 // >= 0
CLI::Validator NumberWithin(double lo, double hi);  // lo <= v <= hi

// `v` with `decimals` digits after the point ("%.*f").
std::string Fixed(double v, int decimals);

}  // namespace kt::app
