#include "kinetrace/core/interrupt_cleanup.h"

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstring>

namespace kt {
namespace {

constexpr int kSlots = 256;
constexpr std::size_t kMaxPath = 4096;

// Slot states: 0 free, 1 being filled or emptied, 2 holds a path to remove.
std::atomic<int> g_state[kSlots];
char g_path[kSlots][kMaxPath];

extern "C" void RemoveTemporariesAndExit(int sig) {
  for (int i = 0; i < kSlots; ++i) {
    if (g_state[i].load(std::memory_order_acquire) == 2) ::unlink(g_path[i]);
  }
  ::_exit(128 + sig);
}

}  // namespace

int RegisterTemporaryFile(const std::string& path) {
  if (path.size() >= kMaxPath) return -1;
  for (int i = 0; i < kSlots; ++i) {
    int expected = 0;
    if (g_state[i].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
      std::memcpy(g_path[i], path.c_str(), path.size() + 1);
      g_state[i].store(2, std::memory_order_release);
      return i;
    }
  }
  return -1;
}

void UnregisterTemporaryFile(int slot) {
  if (slot < 0 || slot >= kSlots) return;
  g_state[slot].store(1, std::memory_order_release);
  g_state[slot].store(0, std::memory_order_release);
}

void InstallInterruptCleanup() {
  struct sigaction action;
  std::memset(&action, 0, sizeof action);
  action.sa_handler = RemoveTemporariesAndExit;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

}  // namespace kt
