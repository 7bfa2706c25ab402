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

// Whether `a` and `b` name one file: the same resolved path, or one existing file.
bool SameFile(const std::string& a, const std::string& b) {
  namespace fs = std::filesystem;
  std::error_code ec_a, ec_b;
  const fs::path ra = fs::weakly_canonical(fs::absolute(a, ec_a), ec_a);
  const fs::path rb = fs::weakly_canonical(fs::absolute(b, ec_b), ec_b);
  if (!ec_a && !ec_b && ra == rb) return true;
  std::error_code ec;
  return fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec) && !ec;
}

}  // namespace

void CheckOutputsDistinct(const std::vector<NamedPath>& inputs,
                          const std::vector<NamedPath>& outputs) {
  for (std::size_t o = 0; o < outputs.size(); ++o) {
    const NamedPath& out = outputs[o];
    if (out.path.empty()) continue;
    for (const NamedPath& in : inputs) {
      if (!in.path.empty() && SameFile(out.path, in.path)) {
        throw Error::Usage(out.role + " '" + out.path + "' would overwrite " + in.role + " '" +
                           in.path + "' (an input)");
      }
    }
    for (std::size_t k = 0; k < o; ++k) {
      if (!outputs[k].path.empty() && SameFile(out.path, outputs[k].path)) {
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
