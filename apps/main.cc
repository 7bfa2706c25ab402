// kinetrace — command line entry point. Thin: parse, call the libraries, report.
//
// Exit codes: 0 success, 1 a failed fit or another failure, 2 usage error, 3 bad input,
// 4 systematic error found, 5 insufficient observations to test (diagnose, run).
#include <glog/logging.h>
#include <CLI/CLI.hpp>

#include <exception>
#include <iostream>
#include <string>

#include "commands.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/interrupt_cleanup.h"

namespace {

// glog (Ceres logs through it): only FATAL messages (a failed CHECK) reach stderr and no log file
// is written. A solver that gives up on a frame is reported by kinetrace itself (the frame counted
// as failed and named), so Ceres's own ERROR line would only repeat it. glog's flags are set
// through its functions: Debian's libglog keeps its own copy of the FLAGS_ variables.
void InitLogging(const char* argv0) {
  google::InitGoogleLogging(argv0);
  google::SetStderrLogging(google::GLOG_FATAL);
  for (google::LogSeverity s : {google::GLOG_INFO, google::GLOG_WARNING, google::GLOG_ERROR}) {
    google::SetLogDestination(s, "");  // no log file
  }
}

}  // namespace

int main(int argc, char** argv) {
  InitLogging(argc > 0 ? argv[0] : "kinetrace");
  CLI::App app{
      "kinetrace — multi-camera motion capture for biomechanics: calibrate, detect, triangulate, "
      "diagnose, smooth, fit.",
      "kinetrace"};
  app.set_version_flag("--version", std::string("kinetrace ") + KT_VERSION);
  app.require_subcommand(1);
  app.footer(
      "Exit codes: 0 success, 1 the fit failed (fit, run) or another failure, 2 usage error,\n"
      "3 bad input, 4 systematic error found (diagnose, run), 5 too few observations to test\n"
      "for it (insufficient: diagnose, run).\n"
      "Run 'kinetrace SUBCOMMAND --help' for the options of a subcommand.");

  kt::InstallInterruptCleanup();
  kt::app::Runner runner;
  kt::app::RegisterInfo(app, &runner);
  kt::app::RegisterConvert(app, &runner);
  kt::app::RegisterSmooth(app, &runner);
  kt::app::RegisterReconstruct(app, &runner);
  kt::app::RegisterFit(app, &runner);
  kt::app::RegisterSynth(app, &runner);
  kt::app::RegisterDiagnose(app, &runner);
  kt::app::RegisterCalibrate(app, &runner);
  kt::app::RegisterSync(app, &runner);
  kt::app::RegisterRun(app, &runner);
  kt::app::RegisterDemo(app, &runner);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // A first word that is neither an option nor a subcommand: name it and the subcommands.
    const CLI::App& commands = app;
    std::string names;
    bool known = false;
    for (const CLI::App* sub : commands.get_subcommands([](const CLI::App*) { return true; })) {
      names += (names.empty() ? "" : ", ") + sub->get_name();
      known = known || (argc > 1 && sub->get_name() == argv[1]);
    }
    if (argc > 1 && argv[1][0] != '-' && !known) {
      std::cerr << "kinetrace: error: unknown subcommand '" << argv[1] << "' (" << names << ")\n";
      return 2;
    }
    app.exit(e);
    return 2;
  }

  try {
    return runner ? runner() : 2;
  } catch (const kt::Error& e) {
    std::cerr << "kinetrace: error: " << e.what() << "\n";
    return e.exit_code();
  } catch (const std::bad_alloc&) {
    std::cerr << "kinetrace: error: out of memory\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "kinetrace: error: " << e.what() << "\n";
    return 1;
  }
}
