// Removal of temporary files and folders on an interrupt. A file or folder that is being written
// and must not survive an interrupted run (an atomic write's temporary, a video being encoded, a
// staging folder) is registered while it is written; on SIGINT or SIGTERM the handler installed
// by InstallInterruptCleanup removes every registered path and ends the process with exit code
// 130 (SIGINT) or 143 (SIGTERM). Complete outputs (already renamed into place) are left as they
// are. While an InterruptDeferral is alive an interrupt only is recorded; it takes effect when
// the last deferral ends, so a commit of several renames is never cut in half.
#pragma once

#include <string>

namespace kt {

enum class TemporaryKind {
  kFile,    // removed with unlink
  kFolder,  // removed with everything in it (at most 16 levels deep)
};

// Registers `path` for removal on an interrupt; returns its slot (−1 when the table of 256 slots
// is full or the path is longer than 4095 bytes: then it is not removed). Thread-safe.
int RegisterTemporaryFile(const std::string& path, TemporaryKind kind = TemporaryKind::kFile);

// Ends the registration of `slot` (−1: nothing). Thread-safe.
void UnregisterTemporaryFile(int slot);

// Installs the SIGINT/SIGTERM handler (idempotent). The handler is async-signal-safe: it only
// removes the registered paths (unlink, rmdir, getdents64) and calls _exit.
void InstallInterruptCleanup();

// Registers a path for the lifetime of the object.
class ScopedTemporaryFile {
 public:
  explicit ScopedTemporaryFile(const std::string& path, TemporaryKind kind = TemporaryKind::kFile)
      : slot_(RegisterTemporaryFile(path, kind)) {}
  ~ScopedTemporaryFile() { UnregisterTemporaryFile(slot_); }
  ScopedTemporaryFile(const ScopedTemporaryFile&) = delete;
  ScopedTemporaryFile& operator=(const ScopedTemporaryFile&) = delete;

 private:
  int slot_;
};

// Holds off interrupts for its lifetime (nestable, any thread): a SIGINT/SIGTERM that arrives
// meanwhile is acted on — cleanup and exit — when the last deferral is destroyed. Keep the
// deferred section short (renames, a small file).
class InterruptDeferral {
 public:
  InterruptDeferral();
  ~InterruptDeferral();
  InterruptDeferral(const InterruptDeferral&) = delete;
  InterruptDeferral& operator=(const InterruptDeferral&) = delete;
};

// Test hook: raises SIGINT in the calling thread when the environment variable
// KINETRACE_TEST_INTERRUPT equals `point` (read once per process). Without the variable it does
// nothing. The points a command passes are listed in docs/decisions.md.
void InterruptPoint(const char* point);

}  // namespace kt
