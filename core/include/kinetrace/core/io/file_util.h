// File helpers shared by every reader and writer: whole-file reads with clear errors, and
// atomic writes (a temporary file in the target's folder, renamed over the target only when
// complete, so no half-written output is ever left behind).
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace kt {

// Reads the whole file as bytes. Throws kt::Error (kIo) naming the file when it cannot.
std::string ReadFileToString(const std::string& path);

// Writes `content` to `path` atomically. Throws kt::Error (kIo) on failure; the target is
// then untouched and no temporary file remains.
void WriteFileAtomically(const std::string& path, std::string_view content);

// Calls `write` with a stream on a temporary file next to `path`, then renames it over
// `path`. If `write` throws, the temporary is removed and the exception propagates.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write);

// A file a command reads or writes, with the option or role that names it in messages
// ("--out", "the session's calibration file").
struct NamedPath {
  std::string role;
  std::string path;  // empty: not used (skipped)
};

// Refuses a command whose outputs would replace one of its inputs or each other: two paths are
// the same file when they resolve to the same absolute path (symbolic links and `..` followed,
// the file need not exist) or name one existing file (hard links). Throws kt::Error (kUsage)
// naming both roles and paths. Empty paths are skipped.
void CheckOutputsDistinct(const std::vector<NamedPath>& inputs,
                          const std::vector<NamedPath>& outputs);

// Creates the parent folders of every non-empty path, so that a mistyped output folder fails
// before any output is written. Throws kt::Error (kIo) naming the path and the folder.
void CreateParentFolders(const std::vector<std::string>& paths);

// Lower-case file extension without the dot ("c3d", "trc"); empty when there is none.
std::string FileExtension(const std::string& path);

}  // namespace kt
