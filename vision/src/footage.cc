#include "kinetrace/vision/footage.h"

#include "decode_errors.h"
#include "video_encoder.h"

#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <set>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/interrupt_cleanup.h"

namespace kt::vision {
namespace fs = std::filesystem;
namespace {

bool IsImageFile(const fs::path& p) {
  static const std::set<std::string> kExt = {".png",  ".jpg", ".jpeg", ".tif",
                                             ".tiff", ".bmp", ".pgm",  ".ppm"};
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return kExt.count(e) > 0;
}

void ToGray(const cv::Mat& in, Frame* out) {
  cv::Mat g;
  if (in.channels() == 1) {
    g = in;
  } else if (in.channels() == 3) {
    cv::cvtColor(in, g, cv::COLOR_BGR2GRAY);
  } else {
    cv::cvtColor(in, g, cv::COLOR_BGRA2GRAY);
  }
  if (g.depth() != CV_8U) g.convertTo(g, CV_8U);
  out->width = g.cols;
  out->height = g.rows;
  out->pixels.resize(static_cast<std::size_t>(g.cols) * g.rows);
  for (int r = 0; r < g.rows; ++r) {
    std::copy(g.ptr<std::uint8_t>(r), g.ptr<std::uint8_t>(r) + g.cols,
              out->pixels.data() + static_cast<std::size_t>(r) * g.cols);
  }
}

}  // namespace

struct FrameReader::Impl {
  Impl() : error_slot(internal::AcquireDecodeErrorSlot()) {}
  ~Impl() {
    capture.release();  // ends the decoder's threads before the slot is freed
    internal::ReleaseDecodeErrorSlot(error_slot);
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  int error_slot;  // counts FFmpeg's decoding errors for this video
  cv::VideoCapture capture;
  std::vector<std::string> images;  // empty for videos
  cv::Mat scratch;
  // Uncompressed 8-bit grey video ('Y800', e.g. kRaw): the demuxed packets are the frames, read
  // without decoding (OpenCV's raw mode), which skips a grey → BGR → grey round trip (≈ 2 ms per
  // 720p frame). Set only after the first packet was verified equal to the decoded first frame.
  bool raw_grey = false;

  bool Open(const std::string& path) {
    const bool opened = internal::OpenAttributed(
        error_slot, [&] { return capture.open(path, cv::CAP_FFMPEG) && capture.isOpened(); });
    if (!opened) return false;
    if (raw_grey) capture.set(cv::CAP_PROP_FORMAT, -1);
    return true;
  }
};

namespace {

bool IsGreyFourcc(int fourcc) {
  return fourcc == cv::VideoWriter::fourcc('Y', '8', '0', '0') ||
         fourcc == cv::VideoWriter::fourcc('G', 'R', 'E', 'Y') ||
         fourcc == cv::VideoWriter::fourcc('Y', '8', ' ', ' ');
}

// Whether `path`'s packets are its grey frames, row after row: the first packet, read in raw
// mode, has width × height bytes equal to the first decoded frame.
bool PacketsAreGreyFrames(const std::string& path, int width, int height) {
  cv::VideoCapture decoded(path, cv::CAP_FFMPEG), raw(path, cv::CAP_FFMPEG);
  if (!decoded.isOpened() || !raw.isOpened() || !raw.set(cv::CAP_PROP_FORMAT, -1)) return false;
  cv::Mat frame, packet;
  if (!decoded.read(frame) || !raw.read(packet) || frame.empty()) return false;
  const std::size_t n = static_cast<std::size_t>(width) * height;
  if (frame.cols != width || frame.rows != height || !packet.isContinuous() ||
      packet.total() * packet.elemSize() != n) {
    return false;
  }
  Frame grey;
  ToGray(frame, &grey);
  return std::equal(grey.pixels.begin(), grey.pixels.end(), packet.ptr<std::uint8_t>());
}

}  // namespace

FrameReader::FrameReader(const std::string& path) : impl_(std::make_unique<Impl>()), path_(path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    for (const auto& e : fs::directory_iterator(path, ec)) {
      if (e.is_regular_file() && IsImageFile(e.path())) impl_->images.push_back(e.path().string());
    }
    std::sort(impl_->images.begin(), impl_->images.end());
    if (impl_->images.empty()) throw Error::BadInput(path, "the folder holds no image files");
    const cv::Mat first = cv::imread(impl_->images.front(), cv::IMREAD_UNCHANGED);
    if (first.empty()) throw Error::BadInput(impl_->images.front(), "cannot decode the image");
    width_ = first.cols;
    height_ = first.rows;
    frame_count_ = static_cast<int>(impl_->images.size());
    return;
  }
  if (!fs::exists(path, ec)) throw Error::Io(path, "no such file or folder");
  if (::access(path.c_str(), R_OK) != 0) {
    throw Error::Io(path, std::string("cannot read the video: ") + std::strerror(errno));
  }
  if (!impl_->Open(path)) {
    throw Error::BadInput(path, "cannot open the video (not a format FFmpeg reads?)");
  }
  width_ = static_cast<int>(impl_->capture.get(cv::CAP_PROP_FRAME_WIDTH));
  height_ = static_cast<int>(impl_->capture.get(cv::CAP_PROP_FRAME_HEIGHT));
  frame_count_ = static_cast<int>(impl_->capture.get(cv::CAP_PROP_FRAME_COUNT));
  fps_ = impl_->capture.get(cv::CAP_PROP_FPS);
  if (width_ <= 0 || height_ <= 0) throw Error::BadInput(path, "the video has no frame size");
  if (IsGreyFourcc(static_cast<int>(impl_->capture.get(cv::CAP_PROP_FOURCC))) &&
      PacketsAreGreyFrames(path, width_, height_)) {
    impl_->raw_grey = true;
    impl_->capture.set(cv::CAP_PROP_FORMAT, -1);
  }
}

FrameReader::~FrameReader() = default;
FrameReader::FrameReader(FrameReader&&) noexcept = default;
FrameReader& FrameReader::operator=(FrameReader&&) noexcept = default;

bool FrameReader::reads_packets() const { return impl_->raw_grey; }

int FrameReader::decode_errors() const { return internal::DecodeErrors(impl_->error_slot); }

bool FrameReader::Next(Frame* frame) {
  if (!impl_->images.empty()) {
    if (position_ >= static_cast<int>(impl_->images.size())) return false;
    const std::string& file = impl_->images[position_];
    const cv::Mat m = cv::imread(file, cv::IMREAD_UNCHANGED);
    if (m.empty()) throw Error::BadInput(file, "cannot decode the image");
    if (m.cols != width_ || m.rows != height_) {
      throw Error::BadInput(file, "image size " + std::to_string(m.cols) + "×" +
                                      std::to_string(m.rows) +
                                      " differs from the folder's first (" +
                                      std::to_string(width_) + "×" + std::to_string(height_) + ")");
    }
    ToGray(m, frame);
    ++position_;
    return true;
  }
  {
    const internal::DecodeAttribution attribution(impl_->error_slot);
    if (!impl_->capture.read(impl_->scratch) || impl_->scratch.empty()) return false;
  }
  if (impl_->raw_grey) {
    const std::size_t n = static_cast<std::size_t>(width_) * height_;
    if (!impl_->scratch.isContinuous() || impl_->scratch.total() * impl_->scratch.elemSize() != n) {
      throw Error::BadInput(path_, "frame " + std::to_string(position_) + ": " +
                                       std::to_string(impl_->scratch.total()) +
                                       " bytes of grey video for a " + std::to_string(width_) +
                                       "×" + std::to_string(height_) + " frame");
    }
    frame->width = width_;
    frame->height = height_;
    frame->pixels.assign(impl_->scratch.ptr<std::uint8_t>(),
                         impl_->scratch.ptr<std::uint8_t>() + n);
    ++position_;
    return true;
  }
  if (impl_->scratch.cols != width_ || impl_->scratch.rows != height_) {
    throw Error::BadInput(path_, "frame " + std::to_string(position_) + " changes the frame size");
  }
  ToGray(impl_->scratch, frame);
  ++position_;
  return true;
}

void FrameReader::SeekTo(int index) {
  if (index < 0) throw Error::Usage("FrameReader::SeekTo: negative frame index");
  if (!impl_->images.empty()) {
    position_ = index;
    return;
  }
  if (index < position_) {
    impl_->capture.release();
    if (!impl_->Open(path_)) throw Error::Io(path_, "cannot reopen the video");
    position_ = 0;
  }
  const internal::DecodeAttribution attribution(impl_->error_slot);
  while (position_ < index && impl_->capture.grab()) ++position_;
}

const char* ToString(FootageFormat f) {
  switch (f) {
    case FootageFormat::kRaw:
      return "raw";
    case FootageFormat::kFfv1:
      return "ffv1";
    case FootageFormat::kMp4:
      return "mp4";
    case FootageFormat::kPng:
      return "png";
  }
  return "unknown";
}

FootageFormat ParseFootageFormat(const std::string& name) {
  if (name == "raw") return FootageFormat::kRaw;
  if (name == "ffv1") return FootageFormat::kFfv1;
  if (name == "mp4" || name == "h264" || name == "mp4v") return FootageFormat::kMp4;
  if (name == "png") return FootageFormat::kPng;
  throw Error::Usage("unknown footage format '" + name + "' (raw, ffv1, mp4 or png)");
}

std::string FootagePath(const std::string& stem, FootageFormat format) {
  switch (format) {
    case FootageFormat::kRaw:
    case FootageFormat::kFfv1:
      return stem + ".mkv";
    case FootageFormat::kMp4:
      return stem + ".mp4";
    case FootageFormat::kPng:
      return stem;
  }
  return stem;
}

const char* ToString(VideoCodec codec) {
  switch (codec) {
    case VideoCodec::kH264:
      return "h264";
    case VideoCodec::kH265:
      return "h265";
  }
  return "unknown";
}

VideoCodec ParseVideoCodec(const std::string& name) {
  if (name == "h264") return VideoCodec::kH264;
  if (name == "h265") return VideoCodec::kH265;
  throw Error::Usage("unknown video codec '" + name + "' (h264 or h265)");
}

struct FrameWriter::Impl {
  cv::VideoWriter writer;
  std::unique_ptr<internal::VideoEncoder> encoder;  // kMp4 at a chosen bitrate
  std::optional<ScopedTemporaryFile> temporary;     // the video file being encoded
};

FrameWriter::FrameWriter(const std::string& path, FootageFormat format, int width, int height,
                         double fps, const VideoEncoding& encoding)
    : impl_(std::make_unique<Impl>()),
      path_(path),
      format_(format),
      width_(width),
      height_(height) {
  if (width <= 0 || height <= 0 || !(fps > 0.0)) {
    throw Error::Usage("FrameWriter: frame size and fps must be positive");
  }
  if (encoding.bitrate_bps != 0.0 && !(encoding.bitrate_bps > 1e4 && encoding.bitrate_bps < 1e9)) {
    throw Error::Usage("FrameWriter: bitrate " + FormatNumber(encoding.bitrate_bps) +
                       " bit/s is outside (1e4, 1e9) (0: the encoder's default)");
  }
  if (encoding.keyframe_interval < 0) {
    throw Error::Usage("FrameWriter: negative keyframe interval " +
                       std::to_string(encoding.keyframe_interval));
  }
  const bool libav = format == FootageFormat::kMp4 && encoding.bitrate_bps > 0.0;
  if (libav && (width % 2 != 0 || height % 2 != 0)) {
    throw Error::Usage("FrameWriter: " + std::string(ToString(encoding.codec)) +
                       " footage needs an even frame size, not " + std::to_string(width) + "×" +
                       std::to_string(height));
  }
  const fs::path p(path);
  std::error_code ec;
  if (p.has_parent_path()) fs::create_directories(p.parent_path(), ec);
  if (format == FootageFormat::kPng) {
    temp_ = path + ".partial";
    fs::remove_all(temp_, ec);
    if (!fs::create_directories(temp_, ec)) throw Error::Io(temp_, "cannot create the folder");
    impl_->temporary.emplace(temp_, TemporaryKind::kFolder);  // removed on an interrupt
    return;
  }
  // Keep the extension so that FFmpeg picks the container.
  temp_ = (p.parent_path() / (p.stem().string() + ".partial" + p.extension().string())).string();
  if (libav) {
    impl_->temporary.emplace(temp_);  // removed if the process is interrupted
    try {
      impl_->encoder =
          std::make_unique<internal::VideoEncoder>(temp_, path, width, height, fps, encoding);
    } catch (...) {
      impl_->encoder.reset();
      std::remove(temp_.c_str());
      throw;
    }
    return;
  }
  bool ok = false;
  if (format == FootageFormat::kRaw) {
    // 'Y800' is FFmpeg's rawvideo tag for 8-bit grey; OpenCV keeps grey input grey for rawvideo.
    ok = impl_->writer.open(temp_, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('Y', '8', '0', '0'), fps,
                            cv::Size(width, height), false);
  } else if (format == FootageFormat::kFfv1) {
    ok = impl_->writer.open(temp_, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), fps,
                            cv::Size(width, height), false);
  } else {
    ok = impl_->writer.open(temp_, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('a', 'v', 'c', '1'), fps,
                            cv::Size(width, height), false);
    if (!ok) {
      ok = impl_->writer.open(temp_, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('m', 'p', '4', 'v'),
                              fps, cv::Size(width, height), false);
    }
  }
  impl_->temporary.emplace(temp_);  // removed if the process is interrupted
  if (!ok || !impl_->writer.isOpened()) {
    std::remove(temp_.c_str());
    throw Error::Io(path, std::string("cannot open the ") + ToString(format) + " encoder");
  }
}

FrameWriter::~FrameWriter() {
  if (closed_) return;
  impl_->encoder.reset();
  impl_->writer.release();
  std::error_code ec;
  fs::remove_all(temp_, ec);
}

void FrameWriter::Write(const Frame& frame) {
  Write(frame.pixels.data(), frame.width, frame.height);
}

void FrameWriter::Write(const std::uint8_t* pixels, int width, int height) {
  if (closed_) throw Error::Usage("FrameWriter: write after Close");
  if (width != width_ || height != height_) {
    throw Error::Usage("FrameWriter: frame size " + std::to_string(width) + "×" +
                       std::to_string(height) + " differs from the footage's " +
                       std::to_string(width_) + "×" + std::to_string(height_));
  }
  const cv::Mat m(height, width, CV_8UC1, const_cast<std::uint8_t*>(pixels));
  if (format_ == FootageFormat::kPng) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.png", frames_);
    const std::string file = (fs::path(temp_) / name).string();
    if (!cv::imwrite(file, m)) throw Error::Io(file, "cannot write the image");
  } else if (impl_->encoder) {
    impl_->encoder->Write(pixels);
  } else {
    impl_->writer.write(m);
  }
  ++frames_;
}

namespace {

// The number of frames in the finished temporary output `temp`: decoded images for a video,
// image files for a PNG folder.
int CountWrittenFrames(const std::string& temp, FootageFormat format) {
  int n = 0;
  std::error_code ec;
  if (format == FootageFormat::kPng) {
    for (fs::directory_iterator it(temp, ec), end; !ec && it != end; it.increment(ec)) {
      if (it->path().extension() == ".png" && it->file_size(ec) > 0) ++n;
    }
    return n;
  }
  cv::VideoCapture capture(temp, cv::CAP_FFMPEG);
  if (!capture.isOpened()) return 0;
  while (capture.grab()) ++n;
  return n;
}

}  // namespace

void FrameWriter::Close() {
  if (closed_) return;
  std::error_code ec;
  if (impl_->encoder) {
    try {
      impl_->encoder->Finish();
    } catch (...) {
      impl_->encoder.reset();
      fs::remove_all(temp_, ec);
      throw;
    }
    impl_->encoder.reset();
  }
  impl_->writer.release();
  const int readable = CountWrittenFrames(temp_, format_);
  if (readable != frames_) {
    fs::remove_all(temp_, ec);
    throw Error::Io(path_, std::to_string(frames_) + " frames written but " +
                               std::to_string(readable) +
                               " read back (disk full, or a file size limit?)");
  }
  fs::remove_all(path_, ec);
  fs::rename(temp_, path_, ec);
  if (ec) throw Error::Io(path_, "cannot move the footage into place: " + ec.message());
  impl_->temporary.reset();
  closed_ = true;
}

}  // namespace kt::vision
