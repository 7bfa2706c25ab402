#include "options.h"

#include <cstdio>

namespace kt::app {

void AddThreadsOption(CLI::App* cmd, int* threads) {
  cmd->add_option("--threads", *threads,
                  "worker threads (0 = all cores; the results do not depend on it)")
      ->check(CLI::NonNegativeNumber);
}

void AddQuietFlag(CLI::App* cmd, bool* quiet, const std::string& what) {
  cmd->add_flag("-q,--quiet", *quiet, what);
}

std::string Fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

}  // namespace kt::app
