#include "video_encoder.h"

#include "decode_errors.h"

#include <cmath>
#include <cstring>
#include <mutex>
#include <string>

#include "kinetrace/core/error.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/mathematics.h>
#include <libavutil/opt.h>
}

namespace kt::vision::internal {
namespace {

// Encoders are opened and closed one at a time, process-wide: libx265 sets up global tables when
// an encoder opens and does not guard them against concurrent opens (x265 issue #245), and synth
// opens one encoder per camera on parallel threads (docs/decisions.md, "Opening x265 encoders").
std::mutex& EncoderOpenMutex() {
  static std::mutex m;
  return m;
}

struct FormatContextDeleter {
  void operator()(AVFormatContext* f) const {
    if (f->pb != nullptr && !(f->oformat->flags & AVFMT_NOFILE)) avio_closep(&f->pb);
    avformat_free_context(f);
  }
};
struct CodecContextDeleter {
  void operator()(AVCodecContext* c) const {
    const EncodeScope quiet;  // x264 prints its statistics when closed
    const std::lock_guard<std::mutex> lock(EncoderOpenMutex());
    avcodec_free_context(&c);
  }
};
struct FrameDeleter {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};
struct PacketDeleter {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};

std::string AvError(int code) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {};
  if (av_strerror(code, text, sizeof text) < 0) {
    return "FFmpeg error " + std::to_string(code);
  }
  return text;
}

}  // namespace

struct VideoEncoder::Impl {
  std::string error_path;
  std::unique_ptr<AVFormatContext, FormatContextDeleter> format;
  std::unique_ptr<AVCodecContext, CodecContextDeleter> codec;
  std::unique_ptr<AVFrame, FrameDeleter> frame;
  std::unique_ptr<AVPacket, PacketDeleter> packet;
  AVStream* stream = nullptr;  // owned by `format`
  std::int64_t next_pts = 0;
  bool finished = false;

  // Throws kt::Error (kIo) for a negative FFmpeg result `code` of `what`, with the encoder's
  // last logged error when there is one.
  void Check(int code, const char* what, const EncodeScope& scope) const {
    if (code >= 0) return;
    std::string message = std::string(what) + ": " + AvError(code);
    if (!scope.last_error().empty()) message += " (" + scope.last_error() + ")";
    throw Error::Io(error_path, message);
  }

  // Sends `f` (nullptr: end of stream) and writes the packets the encoder returns.
  void Encode(const AVFrame* f, const EncodeScope& scope) {
    Check(avcodec_send_frame(codec.get(), f), "cannot send a frame to the encoder", scope);
    for (;;) {
      const int r = avcodec_receive_packet(codec.get(), packet.get());
      if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) return;
      Check(r, "the encoder failed", scope);
      av_packet_rescale_ts(packet.get(), codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      // Takes the packet's reference (unreferenced on return, also on failure).
      Check(av_interleaved_write_frame(format.get(), packet.get()), "cannot write a packet", scope);
    }
  }
};

VideoEncoder::VideoEncoder(const std::string& file, const std::string& error_path, int width,
                           int height, double fps, const VideoEncoding& encoding)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.error_path = error_path;
  const EncodeScope scope;
  const bool h265 = encoding.codec == VideoCodec::kH265;
  const char* encoder_name = h265 ? "libx265" : "libx264";
  const AVCodec* encoder = avcodec_find_encoder_by_name(encoder_name);
  if (encoder == nullptr) {
    throw Error::Io(error_path, std::string("the local FFmpeg has no ") + encoder_name +
                                    " encoder (needed for " + ToString(encoding.codec) + ")");
  }

  AVFormatContext* format = nullptr;
  m.Check(avformat_alloc_output_context2(&format, nullptr, "mp4", file.c_str()),
          "cannot set up the mp4 container", scope);
  m.format.reset(format);
  m.format->flags |= AVFMT_FLAG_BITEXACT;  // no version strings or wall-clock times
  m.stream = avformat_new_stream(m.format.get(), nullptr);
  if (m.stream == nullptr) m.Check(AVERROR(ENOMEM), "cannot add the video stream", scope);

  m.codec.reset(avcodec_alloc_context3(encoder));
  if (!m.codec) m.Check(AVERROR(ENOMEM), "cannot allocate the encoder", scope);
  AVCodecContext& c = *m.codec;
  const AVRational rate = av_d2q(fps, 100000);
  c.width = width;
  c.height = height;
  c.pix_fmt = AV_PIX_FMT_YUV420P;
  c.color_range = AVCOL_RANGE_JPEG;  // the grey values are the luma, 0-255
  c.framerate = rate;
  c.time_base = av_inv_q(rate);
  c.sample_aspect_ratio = AVRational{1, 1};
  const auto bitrate = static_cast<std::int64_t>(std::llround(encoding.bitrate_bps));
  c.bit_rate = bitrate;
  c.rc_max_rate = 2 * bitrate;
  c.rc_buffer_size = static_cast<int>(std::min<std::int64_t>(bitrate, INT32_MAX));
  c.gop_size = encoding.keyframe_interval > 0 ? encoding.keyframe_interval
                                              : std::max(1, static_cast<int>(std::lround(fps)));
  c.thread_count = 1;  // deterministic output whatever the machine's core count
  c.flags |= AV_CODEC_FLAG_BITEXACT;
  if (m.format->oformat->flags & AVFMT_GLOBALHEADER) c.flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  if (h265) {
    m.Check(av_opt_set(c.priv_data, "preset", "fast", 0), "cannot set the x265 preset", scope);
    // No B-frames: a clip shorter than libx265's B-frame look-ahead encoded after another clip
    // in the same process got a decode time after its presentation time, which the mp4 muxer
    // refuses (docs/decisions.md); phones' hardware encoders mostly use none either.
    m.Check(av_opt_set(c.priv_data, "x265-params",
                       "pools=none:frame-threads=1:bframes=0:log-level=error", 0),
            "cannot set the x265 parameters", scope);
  } else {
    m.Check(av_opt_set(c.priv_data, "preset", "veryfast", 0), "cannot set the x264 preset", scope);
    // Macroblock-tree rate control reads memory it has not written, so that the same frames
    // encoded after different heap contents give different files (docs/decisions.md); cameras'
    // hardware encoders have no such look-ahead either.
    m.Check(av_opt_set(c.priv_data, "x264-params", "mbtree=0", 0), "cannot set the x264 parameters",
            scope);
  }
  {
    const std::lock_guard<std::mutex> lock(EncoderOpenMutex());
    m.Check(avcodec_open2(&c, encoder, nullptr),
            (std::string("cannot open the ") + encoder_name + " encoder").c_str(), scope);
  }
  m.Check(avcodec_parameters_from_context(m.stream->codecpar, &c),
          "cannot pass the encoder's parameters to the container", scope);
  m.stream->time_base = c.time_base;
  m.stream->avg_frame_rate = rate;

  m.Check(avio_open(&m.format->pb, file.c_str(), AVIO_FLAG_WRITE), "cannot create the file", scope);
  m.Check(avformat_write_header(m.format.get(), nullptr), "cannot write the mp4 header", scope);

  m.frame.reset(av_frame_alloc());
  m.packet.reset(av_packet_alloc());
  if (!m.frame || !m.packet) m.Check(AVERROR(ENOMEM), "cannot allocate a frame", scope);
  m.frame->format = c.pix_fmt;
  m.frame->width = width;
  m.frame->height = height;
  m.frame->color_range = c.color_range;
  m.Check(av_frame_get_buffer(m.frame.get(), 0), "cannot allocate a frame", scope);
}

VideoEncoder::~VideoEncoder() = default;

void VideoEncoder::Write(const std::uint8_t* pixels) {
  Impl& m = *impl_;
  const EncodeScope scope;
  if (m.finished) throw Error::Usage("VideoEncoder: write after Finish");
  // The encoder may still hold the previous frame's buffers: write into fresh ones then.
  m.Check(av_frame_make_writable(m.frame.get()), "cannot allocate a frame", scope);
  AVFrame& f = *m.frame;
  for (int y = 0; y < f.height; ++y) {
    std::memcpy(f.data[0] + static_cast<std::ptrdiff_t>(y) * f.linesize[0],
                pixels + static_cast<std::size_t>(y) * f.width, f.width);
  }
  const int chroma_rows = (f.height + 1) / 2, chroma_width = (f.width + 1) / 2;
  for (int plane = 1; plane <= 2; ++plane) {
    for (int y = 0; y < chroma_rows; ++y) {
      std::memset(f.data[plane] + static_cast<std::ptrdiff_t>(y) * f.linesize[plane], 128,
                  chroma_width);
    }
  }
  f.pts = m.next_pts++;
  m.Encode(&f, scope);
}

void VideoEncoder::Finish() {
  Impl& m = *impl_;
  const EncodeScope scope;
  if (m.finished) return;
  m.finished = true;
  m.Encode(nullptr, scope);
  m.Check(av_write_trailer(m.format.get()), "cannot write the mp4 index", scope);
  m.Check(avio_closep(&m.format->pb), "cannot close the file", scope);
}

}  // namespace kt::vision::internal
