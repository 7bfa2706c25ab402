#include "options.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <utility>

#include "kinetrace/core/error.h"

namespace kt::app {

namespace {

// The option's text for a message: at most 40 characters, quoted.
std::string Shown(const std::string& input) {
  return "'" + (input.size() > 40 ? input.substr(0, 40) + "..." : input) + "'";
}

// A validator accepting the finite numbers for which `ok` holds; `bound` says which ("> 0").
CLI::Validator FiniteNumber(std::function<bool(double)> ok, const std::string& bound,
                            const std::string& description) {
  return CLI::Validator(
      [ok = std::move(ok), bound](std::string& input) -> std::string {
        double v = 0.0;
        if (!CLI::detail::lexical_cast(input, v) || !std::isfinite(v) || !ok(v)) {
          return "must be a finite number " + bound + ", got " + Shown(input);
        }
        return {};
      },
      description);
}

}  // namespace

CLI::Validator SessionFile() {
  return CLI::Validator(
      [](std::string& input) -> std::string {
        namespace fs = std::filesystem;
        std::error_code ec;
        if (!fs::is_directory(input, ec)) return {};
        const fs::path file = fs::path(input) / "session.toml";
        if (!fs::is_regular_file(file, ec)) {
          return "'" + input + "' is a folder without a session.toml";
        }
        input = file.string();
        return {};
      },
      "SESSION.toml or its folder");
}

CLI::Validator PositiveNumber() {
  return FiniteNumber([](double v) { return v > 0.0; }, "> 0", "POSITIVE");
}

CLI::Validator NonNegativeNumber() {
  return FiniteNumber([](double v) { return v >= 0.0; }, ">= 0", "NONNEGATIVE");
}

CLI::Validator NumberWithin(double lo, double hi) {
  const std::string range = FormatNumber(lo) + " to " + FormatNumber(hi);
  return FiniteNumber([lo, hi](double v) { return v >= lo && v <= hi; }, "from " + range,
                      "FLOAT in [" + FormatNumber(lo) + ", " + FormatNumber(hi) + "]");
}

void AddThreadsOption(CLI::App* cmd, int* threads) {
  cmd->add_option("--threads", *threads,
                  "worker threads (0 = all cores; the results do not depend on it)")
      ->check(NonNegativeNumber());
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
