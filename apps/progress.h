// Progress reporting for long stages: a bar with ETA on a terminal, plain lines (every 10 %)
// when stderr is not a terminal, nothing with --quiet.
#pragma once

#include <chrono>
#include <string>

#include "kinetrace/pipeline/run.h"

namespace kt::app {

class Progress {
 public:
  Progress(std::string label, bool quiet);
  ~Progress();
  // Reports `done` of `total` units; cheap to call often (redraws at most 10× per second).
  void Update(long done, long total);
  // Ends the bar with a final line ("label: total/total in 3.2 s").
  void Finish();

 private:
  std::string label_;
  bool quiet_;
  bool tty_;
  bool finished_ = false;
  long done_ = 0, total_ = 0;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

// Reports a pipeline run on stderr as `kinetrace run` does: a Progress per long stage, and
// "run: <line>" per stage and on a stop (nothing with `quiet` but the bars' absence).
void AttachRunProgress(pipeline::RunOptions* options, bool quiet);

}  // namespace kt::app
