#include "progress.h"

#include <unistd.h>

#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

namespace kt::app {

Progress::Progress(std::string label, bool quiet)
    : label_(std::move(label)),
      quiet_(quiet),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_ - std::chrono::seconds(1)) {}

Progress::~Progress() {
  if (!finished_ && tty_ && !quiet_ && total_ > 0) std::cerr << "\n";
}

void Progress::Update(long done, long total) {
  done_ = done;
  total_ = total;
  if (quiet_ || total <= 0) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = static_cast<double>(done) / static_cast<double>(total);
  if (tty_) {
    if (now - last_draw_ < std::chrono::milliseconds(100) && done < total) return;
    last_draw_ = now;
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(frac * kWidth + 0.5);
    char eta[32] = "";
    if (done > 0 && done < total) {
      std::snprintf(eta, sizeof eta, " ETA %.0f s", elapsed * (1.0 - frac) / frac);
    }
    std::cerr << "\r" << label_ << " [" << std::string(filled, '#')
              << std::string(kWidth - filled, '.') << "] " << done << "/" << total << eta << "   "
              << std::flush;
  } else {
    const int decile = static_cast<int>(frac * 10.0);
    if (decile == last_decile_ || done >= total) return;
    last_decile_ = decile;
    std::cerr << label_ << ": " << done << "/" << total << " (" << decile * 10 << " %)\n";
  }
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (quiet_) return;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  char buf[64];
  std::snprintf(buf, sizeof buf, " in %.1f s", elapsed);
  if (tty_) std::cerr << "\r";
  std::cerr << label_ << ": " << total_ << "/" << total_ << buf
            << (tty_ ? "                              \n" : "\n");
}

void AttachRunProgress(pipeline::RunOptions* options, bool quiet) {
  auto bar = std::make_shared<std::optional<Progress>>();
  options->progress = [bar, quiet](pipeline::Stage stage, long done, long total) {
    if (!*bar) bar->emplace(pipeline::StageName(stage), quiet);
    (*bar)->Update(done, total);
  };
  options->stage_done = [bar](const pipeline::StageRecord&) {
    if (*bar) (*bar)->Finish();
    bar->reset();
  };
  options->message = [quiet](const std::string& line) {
    if (!quiet) std::cerr << "run: " << line << "\n";
  };
}

}  // namespace kt::app
