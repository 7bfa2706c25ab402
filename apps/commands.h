// The kinetrace subcommands. Each registers its options on the CLI11 app and runs through a
// plain function that throws kt::Error on failure; main() maps errors to exit codes.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace kt::app {

// Called after parsing to run the selected subcommand; returns the exit code.
using Runner = std::function<int()>;

void RegisterInfo(CLI::App& app, Runner* runner);
void RegisterConvert(CLI::App& app, Runner* runner);
void RegisterRun(CLI::App& app, Runner* runner);
void RegisterDemo(CLI::App& app, Runner* runner);
void RegisterSmooth(CLI::App& app, Runner* runner);
void RegisterReconstruct(CLI::App& app, Runner* runner);
void RegisterFit(CLI::App& app, Runner* runner);
void RegisterSynth(CLI::App& app, Runner* runner);
void RegisterDiagnose(CLI::App& app, Runner* runner);
void RegisterCalibrate(CLI::App& app, Runner* runner);
void RegisterSync(CLI::App& app, Runner* runner);

}  // namespace kt::app
