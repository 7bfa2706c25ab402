// Checks of camera footage before its detections are used: every frame decodes to the end, the
// frame count matches the container's, the frames are not all black or constant, and the
// cameras of one recording are distinct and of consistent length. The checks ride on the decode
// pass the detection makes anyway (FootageInspector is fed every decoded frame), so they cost a
// sparse pixel sample per frame and one hash per camera, not a second decode.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "kinetrace/vision/footage.h"

namespace kt::vision {

struct FootageCheckOptions {
  // A frame is constant when, of its grey levels sampled every `sample_step` pixels along every
  // `sample_step`-th row, at most `outlier_fraction` lie more than `tolerance_dn` from their
  // median. A black, lens-capped or frozen-grey frame (sensor noise and compression ringing
  // stay within a few grey levels) is constant; a frame showing even one small tag on a plain
  // backdrop (a few hundred of its pixels tens of grey levels off the background) is not.
  int tolerance_dn = 16;
  double outlier_fraction = 0.0005;
  int sample_step = 4;
};

// One camera's footage as decoded. Frame counts are frames; rates in frames per second.
struct FootageCheck {
  std::string camera;
  std::string path;
  int width = 0, height = 0;
  double fps = 0.0;                // the container's rate (0 for image folders)
  int container_frames = 0;        // the frame count the container (or folder) reports; 0 = unknown
  int frames = 0;                  // frames decoded to the end
  int constant_frames = 0;         // of those, (nearly) constant (FootageCheckOptions)
  int first_content_frame = -1;    // the first frame that is not constant (−1: none)
  int decode_errors = 0;           // errors FFmpeg reported while decoding (a damaged video)
  std::uint64_t content_hash = 0;  // hash of that frame's pixels (0 when none)
  std::vector<std::string> warnings;  // "<camera>: …", weaker input that still gives results
};

// True when `frame` is (nearly) constant (see FootageCheckOptions).
bool IsConstantFrame(const Frame& frame, const FootageCheckOptions& options = {});

// Collects the per-frame evidence of one camera's footage during the decode pass. Feed it every
// frame Next() returns, in order, then call Finish once.
class FootageInspector {
 public:
  FootageInspector(std::string camera, const FrameReader& reader,
                   const FootageCheckOptions& options = {});
  void Add(const Frame& frame);
  // The result of a reader read from frame 0 to the end. Throws kt::Error (kBadInput, naming the
  // camera and the file) when no frame decoded, when a video decoded fewer frames than its
  // container reports (a truncated or corrupt file: the message names the frame where decoding
  // stopped; container counts derived from a duration are allowed one frame of rounding), or when
  // every frame is constant ("<camera>: every frame is black/constant"). Warns, in the result,
  // for some constant frames (with their count), for more frames than the container reports and
  // for decoding errors (a damaged video the decoder patched up: its frames are usable but parts
  // of them may be wrong). The reader given to the constructor must still exist.
  FootageCheck Finish() const;
  int frames() const { return frames_; }

 private:
  FootageCheckOptions options_;
  FootageCheck check_;
  const FrameReader* reader_;
  int frames_ = 0;
  int constant_ = 0;
};

// Throws kt::Error (kBadInput naming both cameras) when two cameras were given the same
// footage: the same file or folder (after resolving the paths), or the same image size and the
// same first non-constant frame (same index, identical pixels). `checks` in camera order.
void CheckDistinctFootage(const std::vector<FootageCheck>& checks);

// Compares the cameras' lengths in frames of a common clock (`spans[c]`: the reference frames
// camera c covers). Throws kt::Error (kBadInput naming both cameras and both counts) when a
// camera covers at most half of the longest camera's frames (a cut recording or the footage of
// another take); adds a warning to that camera's check when it is shorter by more than one frame
// and more than 2 %.
void CheckFrameSpans(const std::vector<double>& spans, std::vector<FootageCheck>* checks);

}  // namespace kt::vision
