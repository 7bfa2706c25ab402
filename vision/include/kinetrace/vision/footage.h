// Camera footage on disk: video files (anything FFmpeg reads; FFV1 in .mkv is lossless) or
// folders of numbered images (PNG, JPEG, TIFF, BMP), read and written one 8-bit grey frame at a
// time (frames are streamed, never held all in memory). Sizes are in pixels, frame indices
// 0-based, rates in frames per second. Why the raw format is the default: docs/decisions.md,
// "Footage formats".
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace kt::vision {

// An 8-bit grey frame, row-major, stride = width.
struct Frame {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;
};

class FrameReader {
 public:
  // Opens a video file or an image folder (files sorted by name; non-image files ignored).
  // Throws kt::Error (kIo / kBadInput, naming the path) when it cannot be opened, holds no
  // frame, or (folders) the images differ in size.
  explicit FrameReader(const std::string& path);
  ~FrameReader();
  FrameReader(FrameReader&&) noexcept;
  FrameReader& operator=(FrameReader&&) noexcept;

  const std::string& path() const { return path_; }
  int width() const { return width_; }
  int height() const { return height_; }
  // Frame count (videos: as the container reports it, which may be approximate).
  int frame_count() const { return frame_count_; }
  double fps() const { return fps_; }  // 0 for image folders

  // Reads the next frame into `frame`; false at the end. Colour frames are converted to grey
  // (OpenCV's BGR → grey weights). Throws kt::Error (kBadInput) when a frame's size changes.
  bool Next(Frame* frame);
  // Index of the frame the next Next() returns.
  int position() const { return position_; }
  // True when the video's packets are read as the frames without decoding (uncompressed 8-bit
  // grey, 'Y800', verified on the first frame; several times faster than decoding).
  bool reads_packets() const;
  // The errors FFmpeg reported while decoding this video so far (corrupt slices, bad NAL units,
  // missing references): > 0 for a damaged file whose frames the decoder patched up. Always 0
  // for image folders and packet-read videos.
  int decode_errors() const;
  // Skips to frame `index` (≥ 0; kt::Error kUsage otherwise). Videos decode sequentially and are
  // reopened to go back (kt::Error kIo when that fails); past the end, Next() returns false.
  void SeekTo(int index);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string path_;
  int width_ = 0, height_ = 0, frame_count_ = 0, position_ = 0;
  double fps_ = 0.0;
};

// kRaw: uncompressed 8-bit grey frames in Matroska (FFmpeg rawvideo, pix_fmt gray; 0.9 MB per
// 1280×720 frame), the fastest to read; kFfv1: lossless FFV1, smaller but far slower to decode;
// kMp4: lossy (H.264 or MPEG-4 part 2); kPng: a folder of numbered lossless PNGs.
enum class FootageFormat { kRaw, kFfv1, kMp4, kPng };
// "raw", "ffv1", "mp4", "png"; ParseFootageFormat throws kt::Error (kUsage) otherwise.
const char* ToString(FootageFormat format);
FootageFormat ParseFootageFormat(const std::string& name);
// The path to write for a stem: "<stem>.mkv" (raw, FFV1), "<stem>.mp4" (H.264 when the local FFmpeg
// has an encoder, else MPEG-4 part 2), or the folder "<stem>" of numbered PNGs.
std::string FootagePath(const std::string& stem, FootageFormat format);

// Lossy video codecs for kMp4 footage at a chosen bitrate, encoded by FFmpeg's libx264 (preset
// "veryfast") and libx265 (preset "fast"), neither with a tune.
enum class VideoCodec { kH264, kH265 };
// "h264", "h265"; ParseVideoCodec throws kt::Error (kUsage, naming the valid values) otherwise.
const char* ToString(VideoCodec codec);
VideoCodec ParseVideoCodec(const std::string& name);

// How kMp4 footage is encoded (ignored by the other formats). bitrate_bps 0 keeps the default
// encoder (H.264 through OpenCV when the local FFmpeg has one, else MPEG-4 part 2) at its own
// rate. bitrate_bps in (1e4, 1e9) bit/s encodes `codec` through libavcodec at that average rate
// (ABR, capped at twice the rate over a 1 s buffer): 4:2:0 with the grey frame as luma (full
// range, tagged so) and neutral chroma, so the frame size must be even; one encoder thread and
// no wall-clock metadata, so the same frames give a byte-identical file in every run whatever
// the machine's core count (with the same FFmpeg, x264 and x265); nothing printed.
// keyframe_interval: frames from one key frame to the next (≥ 0; 0: round(fps), at least 1); the
// encoder may add more at scene cuts.
struct VideoEncoding {
  VideoCodec codec = VideoCodec::kH264;
  double bitrate_bps = 0.0;
  int keyframe_interval = 0;
};

class FrameWriter {
 public:
  // Starts writing `path` (see FootagePath). Output goes to a temporary name beside it and is
  // renamed into place by Close(), so an interrupted run leaves nothing half-written under the
  // final name. Throws kt::Error (kIo, naming the path) when the encoder (e.g. libx265 missing
  // from the local FFmpeg), file or folder cannot be opened, and (kUsage) for a non-positive size
  // or fps, a bitrate outside (1e4, 1e9) other than 0, a negative keyframe interval or (libav
  // encoding) an odd frame size.
  FrameWriter(const std::string& path, FootageFormat format, int width, int height, double fps,
              const VideoEncoding& encoding = {});
  ~FrameWriter();  // without Close(): removes the temporary output
  FrameWriter(const FrameWriter&) = delete;
  FrameWriter& operator=(const FrameWriter&) = delete;

  // Appends a frame of the writer's size (kt::Error kUsage otherwise; kIo when the encoder fails).
  void Write(const Frame& frame);
  void Write(const std::uint8_t* pixels, int width, int height);
  // Finishes the file, checks it — a video must decode back to every frame written, a PNG
  // folder must hold one image per frame — and renames it into place. Throws kt::Error (kIo,
  // naming the path; the temporary output removed) when the check fails: a full disk, a file
  // size limit or an encoder that gave up.
  void Close();
  int frames_written() const { return frames_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string path_, temp_;
  FootageFormat format_;
  int width_, height_, frames_ = 0;
  bool closed_ = false;
};

}  // namespace kt::vision
