// Removal of temporary files on an interrupt. A file that is being written and must not survive
// an interrupted run (an atomic write's temporary, a video being encoded) is registered while it
// is written; on SIGINT or SIGTERM the handler installed by InstallInterruptCleanup removes every
// registered file and ends the process with exit code 130 (SIGINT) or 143 (SIGTERM). Complete
// outputs (already renamed into place) are left as they are.
#pragma once

#include <string>

namespace kt {

// Registers `path` (a file) for removal on an interrupt; returns its slot (−1 when the table of
// 256 slots is full or the path is longer than 4095 bytes: then it is not removed). Thread-safe.
int RegisterTemporaryFile(const std::string& path);

// Ends the registration of `slot` (−1: nothing). Thread-safe.
void UnregisterTemporaryFile(int slot);

// Installs the SIGINT/SIGTERM handler (idempotent). The handler is async-signal-safe: it only
// unlinks the registered paths and calls _exit.
void InstallInterruptCleanup();

// Registers a path for the lifetime of the object.
class ScopedTemporaryFile {
 public:
  explicit ScopedTemporaryFile(const std::string& path) : slot_(RegisterTemporaryFile(path)) {}
  ~ScopedTemporaryFile() { UnregisterTemporaryFile(slot_); }
  ScopedTemporaryFile(const ScopedTemporaryFile&) = delete;
  ScopedTemporaryFile& operator=(const ScopedTemporaryFile&) = delete;

 private:
  int slot_;
};

}  // namespace kt
