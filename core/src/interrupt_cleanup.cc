#include "kinetrace/core/interrupt_cleanup.h"

#include <fcntl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

namespace kt {
namespace {

constexpr int kSlots = 256;
constexpr std::size_t kMaxPath = 4096;
constexpr int kMaxDepth = 16;

// Slot states: 0 free, 1 being filled or emptied, 2 holds a file, 3 holds a folder.
std::atomic<int> g_state[kSlots];
char g_path[kSlots][kMaxPath];
std::atomic<int> g_deferrals{0};
std::atomic<int> g_pending{0};  // the signal received while deferred (0: none)

// The getdents64 record (the kernel's struct linux_dirent64).
struct DirEntry64 {
  std::uint64_t ino;
  std::int64_t off;
  unsigned short reclen;
  unsigned char type;
  char name[1];
};

// Removes everything in the open folder `fd` (closed on return), `depth` levels below the
// registered folder. Async-signal-safe: only syscalls and a static buffer per level.
void EmptyFolder(int fd, int depth) {
  static char buffers[kMaxDepth][8192];
  char* buf = buffers[depth];
  // A pass reads the folder from its start; entries removed meanwhile may shift the listing,
  // so passes repeat until one removes nothing ("." and ".." are always listed).
  for (bool removed = true; removed;) {
    removed = false;
    ::lseek(fd, 0, SEEK_SET);
    for (;;) {
      const long n = ::syscall(SYS_getdents64, fd, buf, sizeof buffers[0]);
      if (n <= 0) break;
      for (long pos = 0; pos < n;) {
        const auto* e = reinterpret_cast<const DirEntry64*>(buf + pos);
        pos += e->reclen;
        const char* name = e->name;
        if (name[0] == '.' && (name[1] == '\0' || (name[1] == '.' && name[2] == '\0'))) continue;
        if (::unlinkat(fd, name, 0) == 0) {
          removed = true;
          continue;
        }
        if (depth + 1 >= kMaxDepth) continue;
        const int sub = ::openat(fd, name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
        if (sub < 0) continue;
        EmptyFolder(sub, depth + 1);
        if (::unlinkat(fd, name, AT_REMOVEDIR) == 0) removed = true;
      }
    }
  }
  ::close(fd);
}

void RemoveFolder(const char* path) {
  const int fd = ::open(path, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) return;
  EmptyFolder(fd, 0);
  ::rmdir(path);
}

[[noreturn]] void RemoveTemporariesAndExit(int sig) {
  for (int i = 0; i < kSlots; ++i) {
    const int state = g_state[i].load(std::memory_order_acquire);
    if (state == 2) ::unlink(g_path[i]);
    if (state == 3) RemoveFolder(g_path[i]);
  }
  ::_exit(128 + sig);
}

extern "C" void OnInterrupt(int sig) {
  g_pending.store(sig, std::memory_order_seq_cst);
  if (g_deferrals.load(std::memory_order_seq_cst) > 0) return;  // the last deferral acts on it
  RemoveTemporariesAndExit(sig);
}

}  // namespace

int RegisterTemporaryFile(const std::string& path, TemporaryKind kind) {
  if (path.size() >= kMaxPath) return -1;
  for (int i = 0; i < kSlots; ++i) {
    int expected = 0;
    if (g_state[i].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
      std::memcpy(g_path[i], path.c_str(), path.size() + 1);
      g_state[i].store(kind == TemporaryKind::kFolder ? 3 : 2, std::memory_order_release);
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
  action.sa_handler = OnInterrupt;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

InterruptDeferral::InterruptDeferral() { g_deferrals.fetch_add(1, std::memory_order_seq_cst); }

InterruptDeferral::~InterruptDeferral() {
  if (g_deferrals.fetch_sub(1, std::memory_order_seq_cst) != 1) return;
  const int sig = g_pending.load(std::memory_order_seq_cst);
  if (sig != 0) RemoveTemporariesAndExit(sig);
}

void InterruptPoint(const char* point) {
  static const std::string chosen = [] {
    const char* v = std::getenv("KINETRACE_TEST_INTERRUPT");
    return std::string(v ? v : "");
  }();
  if (!chosen.empty() && chosen == point) std::raise(SIGINT);
}

}  // namespace kt
