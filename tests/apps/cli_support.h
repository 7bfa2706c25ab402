// Runs the kinetrace binary for end-to-end command-line tests.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>

#include "test_support.h"

namespace kt::testing {

struct RunResult {
  int exit_code;
  std::string out;  // stdout
  std::string all;  // stdout + stderr
};

// Runs `prefix kinetrace args` through /bin/sh: `prefix` can set environment variables
// ("VAR=value") or limits ("ulimit -f 64; exec").
inline RunResult RunKinetraceWith(const std::string& prefix, const std::string& args) {
  kt::testing::TempDir tmp;
  const std::string err_file = tmp.file("stderr.txt");
  const std::string cmd =
      prefix + " " + std::string(KT_KINETRACE_BINARY) + " " + args + " 2>" + err_file;
  FILE* pipe = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  while (pipe && fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  const int status = pipe ? pclose(pipe) : -1;
  std::ifstream err(err_file);
  const std::string err_text((std::istreambuf_iterator<char>(err)),
                             std::istreambuf_iterator<char>());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out, out + err_text};
}

inline RunResult RunKinetrace(const std::string& args) { return RunKinetraceWith("", args); }

inline std::string Quote(const std::string& s) { return "'" + s + "'"; }

}  // namespace kt::testing
