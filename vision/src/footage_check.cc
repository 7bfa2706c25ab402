#include "kinetrace/vision/footage_check.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "kinetrace/core/error.h"

namespace kt::vision {
namespace {

// FNV-1a over 8-byte words (the tail byte by byte).
std::uint64_t HashPixels(const std::vector<std::uint8_t>& pixels) {
  std::uint64_t h = 1469598103934665603ull;
  const std::size_t n = pixels.size(), words = n / 8;
  for (std::size_t i = 0; i < words; ++i) {
    std::uint64_t w;
    std::memcpy(&w, pixels.data() + 8 * i, 8);
    h = (h ^ w) * 1099511628211ull;
  }
  for (std::size_t i = 8 * words; i < n; ++i) h = (h ^ pixels[i]) * 1099511628211ull;
  return h == 0 ? 1 : h;
}

std::string Resolved(const std::string& path) {
  std::error_code ec;
  std::filesystem::path p = std::filesystem::weakly_canonical(path, ec);
  if (ec) p = std::filesystem::absolute(path, ec).lexically_normal();
  std::string s = p.string();
  while (s.size() > 1 && s.back() == '/') s.pop_back();
  return s;
}

}  // namespace

bool IsConstantFrame(const Frame& frame, const FootageCheckOptions& options) {
  const int step = std::max(1, options.sample_step);
  std::array<int, 256> histogram{};
  int n = 0;
  for (int r = step / 2; r < frame.height; r += step) {
    const std::uint8_t* row = frame.pixels.data() + static_cast<std::size_t>(r) * frame.width;
    for (int c = step / 2; c < frame.width; c += step) {
      ++histogram[row[c]];
      ++n;
    }
  }
  if (n == 0) return true;
  int median = 0, seen = histogram[0];
  while (2 * seen < n) seen += histogram[++median];
  long outliers = 0;
  for (int v = 0; v < 256; ++v) {
    if (std::abs(v - median) > options.tolerance_dn) outliers += histogram[v];
  }
  return static_cast<double>(outliers) <= options.outlier_fraction * n;
}

FootageInspector::FootageInspector(std::string camera, const FrameReader& reader,
                                   const FootageCheckOptions& options)
    : options_(options), reader_(&reader) {
  check_.camera = std::move(camera);
  check_.path = reader.path();
  check_.width = reader.width();
  check_.height = reader.height();
  check_.fps = reader.fps();
  check_.container_frames = std::max(0, reader.frame_count());
}

void FootageInspector::Add(const Frame& frame) {
  if (IsConstantFrame(frame, options_)) {
    ++constant_;
  } else if (check_.first_content_frame < 0) {
    check_.first_content_frame = frames_;
    check_.content_hash = HashPixels(frame.pixels);
  }
  ++frames_;
}

FootageCheck FootageInspector::Finish() const {
  FootageCheck c = check_;
  c.frames = frames_;
  c.constant_frames = constant_;
  const std::string& cam = c.camera;
  if (frames_ == 0) throw Error::BadInput(c.path, cam + ": no frame could be decoded");
  // Image folders count their files exactly; a video container's count may come from its
  // duration × rate (Matroska), which rounds: one frame of slack.
  const bool folder = c.fps == 0.0;
  const int slack = folder ? 0 : 1;
  if (c.container_frames > 0 && frames_ + slack < c.container_frames) {
    throw Error::BadInput(
        c.path, cam + ": decoding stopped at frame " + std::to_string(frames_) + " but the " +
                    (folder ? "folder holds " : "container reports ") +
                    std::to_string(c.container_frames) + " frames (a truncated or corrupt file?)");
  }
  if (constant_ == frames_) {
    throw Error::BadInput(
        c.path, cam + ": every frame is black/constant (" + std::to_string(frames_) + " frames)");
  }
  if (constant_ > 0) {
    c.warnings.push_back(cam + ": " + std::to_string(constant_) + " of " + std::to_string(frames_) +
                         " frames are black/constant");
  }
  c.decode_errors = reader_->decode_errors();
  if (c.decode_errors > 0) {
    c.warnings.push_back(cam + ": FFmpeg reported " + std::to_string(c.decode_errors) +
                         " decoding errors (a damaged video: parts of some frames may be wrong)");
  }
  if (c.container_frames > 0 && frames_ > c.container_frames + slack) {
    c.warnings.push_back(cam + ": " + std::to_string(frames_) +
                         " frames decoded but the container reports " +
                         std::to_string(c.container_frames));
  }
  return c;
}

void CheckDistinctFootage(const std::vector<FootageCheck>& checks) {
  const std::size_t n = checks.size();
  std::vector<std::string> resolved(n);
  for (std::size_t i = 0; i < n; ++i) resolved[i] = Resolved(checks[i].path);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      const FootageCheck& a = checks[i];
      const FootageCheck& b = checks[j];
      if (resolved[i] == resolved[j]) {
        throw Error::BadInput(b.path,
                              a.camera + " and " + b.camera + " are given the same footage");
      }
      if (a.width == b.width && a.height == b.height && a.first_content_frame >= 0 &&
          a.first_content_frame == b.first_content_frame && a.content_hash == b.content_hash) {
        throw Error::BadInput(b.path, a.camera + " and " + b.camera +
                                          " show identical frames (frame " +
                                          std::to_string(a.first_content_frame) + " of " + a.path +
                                          " and " + b.path + "): the same video twice?");
      }
    }
  }
}

void CheckFrameSpans(const std::vector<double>& spans, std::vector<FootageCheck>* checks) {
  const std::size_t n = spans.size();
  if (n < 2) return;
  std::size_t longest = 0;
  for (std::size_t c = 1; c < n; ++c) {
    if (spans[c] > spans[longest]) longest = c;
  }
  auto count = [](double v) { return std::to_string(static_cast<long>(std::lround(v))); };
  for (std::size_t c = 0; c < n; ++c) {
    if (c == longest) continue;
    FootageCheck& k = (*checks)[c];
    const FootageCheck& l = (*checks)[longest];
    const double s = spans[c], m = spans[longest];
    if (2.0 * s <= m) {
      throw Error::BadInput(k.path, k.camera + ": " + count(s) + " frames but " + l.camera +
                                        " has " + count(m) +
                                        " of the same recording (a cut file or another take?)");
    }
    if (m - s > 1.0 && m - s > 0.02 * m) {
      k.warnings.push_back(k.camera + ": " + count(s) + " frames, " + l.camera + " " + count(m));
    }
  }
}

}  // namespace kt::vision
