// The libavcodec/libavformat encoder behind FrameWriter's kMp4 footage at a chosen bitrate:
// H.264 (libx264) or H.265 (libx265) in an mp4 file, one 8-bit grey frame at a time. Every
// failure is a kt::Error (kIo) naming `error_path`; the destructor frees every FFmpeg object
// (the file is closed, not removed: the caller owns it).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "kinetrace/vision/footage.h"

namespace kt::vision::internal {

class VideoEncoder {
 public:
  // Creates `file` (mp4) for width × height frames at `fps`; `encoding.bitrate_bps` > 0, checked
  // by the caller. Errors name `error_path`.
  VideoEncoder(const std::string& file, const std::string& error_path, int width, int height,
               double fps, const VideoEncoding& encoding);
  ~VideoEncoder();
  VideoEncoder(const VideoEncoder&) = delete;
  VideoEncoder& operator=(const VideoEncoder&) = delete;

  // Encodes a width × height grey frame (stride = width).
  void Write(const std::uint8_t* pixels);
  // Flushes the encoder, writes the mp4 index and closes the file. Once only.
  void Finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace kt::vision::internal
