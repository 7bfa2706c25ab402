#include "kinetrace/core/io/file_util.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/interrupt_cleanup.h"

namespace kt {

namespace {

std::string TemporaryPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
}

}  // namespace

std::string ReadFileToString(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw Error::Io(path, "is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error::Io(path, std::string("cannot open for reading: ") + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw Error::Io(path, "read failed");
  return std::move(ss).str();
}

void WriteFileAtomically(const std::string& path, std::string_view content) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
  });
}

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write) {
  const std::string tmp = TemporaryPathFor(path);
  const ScopedTemporaryFile registered(tmp);  // removed if the process is interrupted
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      throw Error::Io(path, std::string("cannot open for writing: ") + std::strerror(errno));
    }
    try {
      write(out);
      out.flush();
      if (!out) throw Error::Io(path, "write failed (disk full?)");
    } catch (...) {
      out.close();
      std::remove(tmp.c_str());
      throw;
    }
    out.close();
    if (!out) {
      std::remove(tmp.c_str());
      throw Error::Io(path, "write failed when closing");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    throw Error::Io(path,
                    std::string("cannot rename temporary file into place: ") + std::strerror(err));
  }
}

std::string FileExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  if (!ext.empty() && ext[0] == '.') ext.erase(0, 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

namespace {

// A path resolved once: absolute, symbolic links and `..` followed (empty when it cannot be),
// and whether the file exists (for the hard-link test).
struct ResolvedPath {
  std::filesystem::path resolved;
  bool exists = false;
};

ResolvedPath Resolve(const std::string& path) {
  namespace fs = std::filesystem;
  ResolvedPath r;
  std::error_code ec;
  const fs::path absolute = fs::absolute(path, ec);
  if (!ec) r.resolved = fs::weakly_canonical(absolute, ec);
  if (ec) r.resolved.clear();
  r.exists = fs::exists(path, ec) && !ec;
  return r;
}

// Whether `a` and `b` (resolved as `ra`, `rb`) name one file: the same resolved path, or one
// existing file.
bool SameFile(const std::string& a, const ResolvedPath& ra, const std::string& b,
              const ResolvedPath& rb) {
  if (!ra.resolved.empty() && ra.resolved == rb.resolved) return true;
  std::error_code ec;
  return ra.exists && rb.exists && std::filesystem::equivalent(a, b, ec) && !ec;
}

}  // namespace

void CheckOutputsDistinct(const std::vector<NamedPath>& inputs,
                          const std::vector<NamedPath>& outputs) {
  std::vector<ResolvedPath> in_resolved, out_resolved;
  for (const NamedPath& in : inputs) in_resolved.push_back(Resolve(in.path));
  for (const NamedPath& out : outputs) out_resolved.push_back(Resolve(out.path));
  for (std::size_t o = 0; o < outputs.size(); ++o) {
    const NamedPath& out = outputs[o];
    if (out.path.empty()) continue;
    for (std::size_t i = 0; i < inputs.size(); ++i) {
      const NamedPath& in = inputs[i];
      if (!in.path.empty() && SameFile(out.path, out_resolved[o], in.path, in_resolved[i])) {
        throw Error::Usage(out.role + " '" + out.path + "' would overwrite " + in.role + " '" +
                           in.path + "' (an input)");
      }
    }
    for (std::size_t k = 0; k < o; ++k) {
      if (!outputs[k].path.empty() &&
          SameFile(out.path, out_resolved[o], outputs[k].path, out_resolved[k])) {
        throw Error::Usage(out.role + " and " + outputs[k].role + " are the same file '" +
                           out.path + "'");
      }
    }
  }
}

void CreateParentFolders(const std::vector<std::string>& paths) {
  namespace fs = std::filesystem;
  for (const std::string& f : paths) {
    const fs::path parent = fs::path(f).parent_path();
    std::error_code ec;
    if (!f.empty() && !parent.empty()) fs::create_directories(parent, ec);
    if (ec) {
      throw Error::Io(f, "cannot create the folder '" + parent.string() + "': " + ec.message());
    }
  }
}

}  // namespace kt
