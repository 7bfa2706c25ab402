#include "kinetrace/calib/calibrate_footage.h"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "kinetrace/calib/rolling_shutter.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/json.h"
#include "kinetrace/core/parallel.h"
#include "kinetrace/vision/footage.h"
#include "kinetrace/vision/footage_check.h"

namespace kt::calib {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// The same error with "camera <name>: " in front of its message.
Error NameCamera(const Error& e, const std::string& name) {
  return Error(e.kind(), "camera " + name + ": " + e.message(), e.file(), e.byte_offset(),
               e.line());
}

// Rethrows the first stored error (lowest index), naming its camera when it is a kt::Error.
void RethrowFirst(const std::vector<std::exception_ptr>& errors,
                  const std::vector<CameraFootage>& footage) {
  for (std::size_t i = 0; i < errors.size(); ++i) {
    if (!errors[i]) continue;
    try {
      std::rethrow_exception(errors[i]);
    } catch (const Error& e) {
      if (e.message().rfind("camera " + footage[i].name, 0) == 0) throw;
      throw NameCamera(e, footage[i].name);
    }
  }
}

struct Detection {
  int camera = 0;
  int frame = 0;
  bool neighbour = false;  // searched only for the corners' velocities (rolling shutter)
  BoardObservation board;
};

// One camera's footage being read by the workers.
struct CameraJob {
  std::mutex mutex;
  std::unique_ptr<vision::FrameReader> reader;
  std::unique_ptr<vision::FootageInspector> inspector;  // fed every frame read (guarded by mutex)
  std::atomic<bool> done{false};
  int next_frame = 0;  // frames read so far (guarded by mutex)
  int searched = 0;    // of those, frames handed to detection (guarded by mutex)
  std::exception_ptr error;
};

struct DetectionOutput {
  std::vector<std::vector<ViewObservation>> views;  // per camera, ascending frame
  // Per camera, ascending frame: detections in the frames after the searched ones, for the
  // corners' velocities only (empty without rolling shutter or with a frame step of 1).
  std::vector<std::vector<ViewObservation>> neighbours;
  std::vector<int> frames;                    // frames read per camera
  std::vector<int> searched;                  // frames searched per camera
  std::vector<vision::FootageCheck> footage;  // per camera (vision::FootageInspector)
  // Per camera: its timing when given (its views resampled to the reference frames, their
  // velocities from the interpolation), and its footage's frame rate (Hz).
  std::vector<std::optional<FootageTiming>> timing;
  std::vector<double> fps;
};

// Below this frame rate (Hz) a frame and the next are too far apart for the corners' velocities
// (footage of stills): no rolling shutter is estimated or corrected.
constexpr double kMinMotionFps = 15.0;

// The frame rate of a camera's footage: its container's, else the options' (0 = unknown).
double FootageFps(const vision::FrameReader& reader, const CalibrateFootageOptions& o) {
  return reader.fps() > 0.0 ? reader.fps() : o.frame_rate_hz;
}

// Whether the detection also searches the frame after each searched one, for the corners'
// velocities: rolling-shutter line delays are estimated or given.
bool NeedsCornerMotion(const CalibrateFootageOptions& o) {
  if (o.rolling_shutter == CalibrateFootageOptions::RollingShutter::kEstimate) return true;
  for (const auto& [name, delay] : o.line_delays_s) {
    if (delay != 0.0) return true;
  }
  return o.fixed_intrinsics && !LineDelaysOf(*o.fixed_intrinsics).empty();
}

// Which frames of camera c are searched: frames 0, step, 2·step, … (views), `keep_frame` (≥ 0, a
// view), and with motion[c] the frame after each of those (neighbours, unless views themselves).
// A camera with a timing (timed[c]) has instead the frames around those reference frames'
// instants searched (as views; ResampleViews interpolates them).
struct FrameSelection {
  int step = 1;
  int keep_frame = -1;
  std::vector<bool> motion;                         // per camera
  std::vector<std::optional<FootageTiming>> timed;  // per camera
  std::vector<double> fps;                          // per camera (Hz; for timed cameras)
  enum Kind { kSkip, kView, kNeighbour };
  Kind operator()(int c, int i) const {
    if (timed[c]) return Around(*timed[c], fps[c], i) ? kView : kSkip;
    if (i % step == 0 || i == keep_frame) return kView;
    if (motion[c] && i > 0 && ((i - 1) % step == 0 || i - 1 == keep_frame)) return kNeighbour;
    return kSkip;
  }
  // Whether the camera's frame i is one of ⌊p⌋ − 1 … ⌊p⌋ + 2 for the position p of some
  // reference frame (a multiple of step, or keep_frame): p ∈ [i − 2, i + 2).
  bool Around(const FootageTiming& t, double rate, int i) const {
    const double lo = t.ReferenceFrameOf(i - 2, rate), hi = t.ReferenceFrameOf(i + 2, rate);
    const double first = std::ceil(lo / step) * step;
    if (first < hi && first >= 0.0) return true;
    return keep_frame >= 0 && keep_frame >= lo && keep_frame < hi;
  }
};

// The selection for `jobs`: neighbours where the corners' velocities are needed and the footage
// runs at video rate; the given timings (throws bad input for a timed camera whose footage has
// no frame rate).
FrameSelection SelectFrames(const std::vector<CameraFootage>& footage,
                            const std::vector<std::unique_ptr<CameraJob>>& jobs,
                            const CalibrateFootageOptions& o, int step, int keep_frame) {
  FrameSelection s{step, keep_frame, {}, {}, {}};
  const bool motion = NeedsCornerMotion(o);
  for (std::size_t c = 0; c < jobs.size(); ++c) {
    const double fps = FootageFps(*jobs[c]->reader, o);
    s.motion.push_back(motion && fps >= kMinMotionFps);
    s.fps.push_back(fps);
    const auto t = o.timing.find(footage[c].name);
    s.timed.push_back(t != o.timing.end() && !t->second.IsIdentity()
                          ? std::optional<FootageTiming>(t->second)
                          : std::nullopt);
    if (s.timed.back() && !(fps > 0.0)) {
      throw Error::BadInput(footage[c].path, "camera " + footage[c].name +
                                                 ": its calibration timing is given but its "
                                                 "footage has no frame rate");
    }
  }
  return s;
}

// Frames searched over all cameras (an upper bound from the containers' frame counts).
long CountSelectedFrames(const std::vector<std::unique_ptr<CameraJob>>& jobs,
                         const FrameSelection& select) {
  long total = 0;
  for (std::size_t c = 0; c < jobs.size(); ++c) {
    const int frames = std::max(0, jobs[c]->reader->frame_count());
    for (int i = 0; i < frames; ++i) {
      total += select(static_cast<int>(c), i) != FrameSelection::kSkip ? 1 : 0;
    }
  }
  return total;
}

// State shared by the detection workers: the cameras' frame queues (the frames `select` picks
// are searched) and the progress count (frames).
struct DetectionQueue {
  DetectionQueue(std::vector<std::unique_ptr<CameraJob>>& jobs_, FrameSelection select_,
                 long total_)
      : jobs(jobs_), select(select_), total(total_) {}
  std::vector<std::unique_ptr<CameraJob>>& jobs;
  FrameSelection select;
  long total = 0;
  std::atomic<long> done{0};
  std::mutex progress_mutex;
  std::atomic<unsigned> round_robin{0};
};

// Takes the next selected frame of some camera that still has frames into `frame`, with its
// camera, frame index and whether it is a neighbour; false when all are exhausted (a reader's
// error is stored in its job).
bool GrabFrame(DetectionQueue& q, vision::Frame* frame, int* camera, int* index, bool* neighbour) {
  auto& jobs = q.jobs;
  const int n = static_cast<int>(jobs.size());
  FrameSelection::Kind kind = FrameSelection::kSkip;
  while (true) {
    const int start = static_cast<int>(q.round_robin++ % static_cast<unsigned>(n));
    bool any_left = false;
    for (int pass = 0; pass < 2; ++pass) {
      for (int k = 0; k < n; ++k) {
        const int c = (start + k) % n;
        CameraJob& j = *jobs[c];
        if (j.done) continue;
        any_left = true;
        std::unique_lock<std::mutex> lock(j.mutex, std::defer_lock);
        if (pass == 0) {
          if (!lock.try_lock()) continue;
        } else {
          lock.lock();
        }
        if (j.done) continue;
        // The next selected frame of this camera (the others are read and skipped).
        bool got = false;
        try {
          while (!got && j.reader->Next(frame)) {
            j.inspector->Add(*frame);
            kind = q.select(c, j.next_frame++);
            got = kind != FrameSelection::kSkip;
          }
        } catch (...) {
          j.error = std::current_exception();
        }
        if (!got) {
          j.done = true;
          continue;
        }
        *camera = c;
        *index = j.next_frame - 1;
        *neighbour = kind == FrameSelection::kNeighbour;
        if (!*neighbour) ++j.searched;
        return true;
      }
      if (!any_left) return false;
    }
  }
}

// One detection worker: searches frames from the queue for the board until it is empty,
// appending the detections (pixels) to `found`; a detection error goes to `error` and stops all.
void DetectWorker(const Board& board, const DetectionOptions& det, const CalibrateFootageOptions& o,
                  DetectionQueue& q, std::vector<Detection>* found, std::exception_ptr* error) {
  vision::Frame frame;
  // Each frame is copied to a 64-byte aligned buffer before detection: OpenCV picks its SIMD
  // code paths (whose rounding differs in the last bits) by buffer alignment, and the
  // alignment of a std::vector depends on the heap layout, which depends on the thread count.
  std::vector<std::uint8_t> storage;
  int camera = 0, index = 0;
  bool neighbour = false;
  try {
    while (GrabFrame(q, &frame, &camera, &index, &neighbour)) {
      const std::size_t bytes = frame.pixels.size();
      storage.resize(bytes + 64);
      const auto address = reinterpret_cast<std::uintptr_t>(storage.data());
      std::uint8_t* const aligned = storage.data() + ((64 - address % 64) % 64);
      std::copy(frame.pixels.begin(), frame.pixels.end(), aligned);
      std::optional<BoardObservation> ob =
          DetectBoard(board, aligned, frame.width, frame.height, frame.width, det);
      if (ob) found->push_back({camera, index, neighbour, std::move(*ob)});
      const long d = ++q.done;
      if (o.progress) {
        std::lock_guard<std::mutex> lock(q.progress_mutex);
        o.progress(d, std::max(q.total, d));
      }
    }
  } catch (...) {
    // DetectBoard throws only for an invalid board or options, the same for every frame.
    *error = std::current_exception();
    for (auto& j : q.jobs) j->done = true;
  }
}

// The detections of all workers as per-camera views in ascending frame order (pixels), with
// the frames read and searched per camera and the selection's timings.
DetectionOutput CollectViews(const std::vector<std::unique_ptr<CameraJob>>& jobs,
                             const FrameSelection& select,
                             std::vector<std::vector<Detection>>& found) {
  const int n = static_cast<int>(jobs.size());
  DetectionOutput out;
  out.timing = select.timed;
  out.fps = select.fps;
  out.views.resize(n);
  out.neighbours.resize(n);
  for (int c = 0; c < n; ++c) {
    out.frames.push_back(jobs[c]->next_frame);
    out.searched.push_back(jobs[c]->searched);
  }
  // The footage checks in camera order (frame k of every camera is the same instant, so their
  // frame counts must agree).
  for (int c = 0; c < n; ++c) out.footage.push_back(jobs[c]->inspector->Finish());
  vision::CheckDistinctFootage(out.footage);
  // A timed camera's span in reference frames.
  std::vector<double> spans;
  for (int c = 0; c < n; ++c) {
    const double frames = out.footage[c].frames;
    spans.push_back(out.timing[c] ? frames / out.timing[c]->rate_ratio : frames);
  }
  vision::CheckFrameSpans(spans, &out.footage);
  std::vector<Detection*> all;
  for (auto& list : found) {
    for (Detection& d : list) all.push_back(&d);
  }
  std::sort(all.begin(), all.end(), [](const Detection* a, const Detection* b) {
    return a->camera != b->camera ? a->camera < b->camera : a->frame < b->frame;
  });
  for (Detection* d : all) {
    ViewObservation v;
    v.camera = d->camera;
    v.frame = d->frame;
    v.corner_ids = std::move(d->board.corner_ids);
    v.pixels = std::move(d->board.pixels);
    v.image_width = jobs[d->camera]->reader->width();
    v.image_height = jobs[d->camera]->reader->height();
    (d->neighbour ? out.neighbours : out.views)[d->camera].push_back(std::move(v));
  }
  return out;
}

// The view of `views` (ascending frames) at one of the two frames around the fractional frame p,
// the nearer first, at which the board lies still: the frame beyond it on the side away from p
// shows every corner within 0.5 px. (The world frame's board lies on the floor; a camera whose
// frame before its instant shows the board still being laid down takes the one after.)
std::optional<ViewObservation> StillView(const std::vector<ViewObservation>& views, double p) {
  const int lo = static_cast<int>(std::floor(p));
  const int first = p - lo <= 0.5 ? lo : lo + 1;
  for (const int k : {first, first == lo ? lo + 1 : lo}) {
    const int other = k >= p ? k + 1 : k - 1;
    const ViewObservation* at = nullptr;
    const ViewObservation* beside = nullptr;
    for (const ViewObservation& v : views) {
      if (v.frame == k) at = &v;
      if (v.frame == other) beside = &v;
    }
    if (at == nullptr || beside == nullptr || at->corner_ids != beside->corner_ids) continue;
    bool still = true;
    for (std::size_t i = 0; i < at->pixels.size() && still; ++i) {
      still = (at->pixels[i] - beside->pixels[i]).norm() <= 0.5;
    }
    if (still) return *at;
  }
  return std::nullopt;
}

// The views of every timed camera of `out` moved to the reference frames 0, step, 2·step, …
// and `keep_frame` (≥ 0) within its footage (ResampleViews).
void ResampleTimedViews(int step, int keep_frame, DetectionOutput* out) {
  for (std::size_t c = 0; c < out->views.size(); ++c) {
    if (!out->timing[c]) continue;
    const FootageTiming& t = *out->timing[c];
    const double last = t.ReferenceFrameOf(out->frames[c], out->fps[c]);
    std::vector<int> reference;
    for (int f = 0; f < last; f += step) reference.push_back(f);
    if (keep_frame >= 0 && keep_frame < last &&
        std::find(reference.begin(), reference.end(), keep_frame) == reference.end()) {
      reference.push_back(keep_frame);
      std::sort(reference.begin(), reference.end());
    }
    std::vector<ViewObservation> moved = ResampleViews(out->views[c], t, out->fps[c], reference);
    if (keep_frame >= 0 && std::none_of(moved.begin(), moved.end(), [&](const ViewObservation& v) {
          return v.frame == keep_frame;
        })) {
      // The world frame's board lies still: a frame around its instant serves where the
      // interpolation spans the moment it was laid down.
      if (std::optional<ViewObservation> still =
              StillView(out->views[c], t.FrameAt(keep_frame, out->fps[c]))) {
        still->frame = keep_frame;
        moved.insert(std::lower_bound(moved.begin(), moved.end(), keep_frame,
                                      [](const ViewObservation& a, int f) { return a.frame < f; }),
                     std::move(*still));
      }
    }
    out->views[c] = std::move(moved);
    out->neighbours[c].clear();
  }
}

// Detects the board in frames 0, step, 2·step, … of every camera, and in frame `keep_frame`
// (≥ 0) too, and in the frames after these when the corners' velocities are needed.
DetectionOutput DetectAll(const Board& board, const std::vector<CameraFootage>& footage,
                          std::vector<std::unique_ptr<CameraJob>>& jobs,
                          const CalibrateFootageOptions& o, int threads, int step, int keep_frame) {
  DetectionOptions det = o.detection;
  det.apriltag.threads = 1;
  const FrameSelection select = SelectFrames(footage, jobs, o, step, keep_frame);
  DetectionQueue q(jobs, select, CountSelectedFrames(jobs, select));

  std::vector<std::vector<Detection>> found(static_cast<std::size_t>(std::max(1, threads)));
  std::vector<std::exception_ptr> detect_errors(found.size());
  // One chunk per worker; each worker takes frames from the shared queue until it is empty.
  ParallelFor(static_cast<long>(found.size()), static_cast<int>(found.size()), 1,
              [&](long first, long last) {
                for (long w = first; w < last; ++w) {
                  DetectWorker(board, det, o, q, &found[w], &detect_errors[w]);
                }
              });
  for (const auto& e : detect_errors) {
    if (e) std::rethrow_exception(e);
  }
  {
    std::vector<std::exception_ptr> errors;
    for (const auto& j : jobs) errors.push_back(j->error);
    RethrowFirst(errors, footage);
  }
  if (o.progress) o.progress(q.done, q.done);
  DetectionOutput out = CollectViews(jobs, select, found);
  ResampleTimedViews(step, keep_frame, &out);
  return out;
}

// The board in frame `k` of `reader`'s footage, searched enlarged (DetectBoardEnlarged).
std::optional<ViewObservation> DetectEnlargedAt(const Board& board, vision::FrameReader& reader,
                                                int k, int camera, const DetectionOptions& det) {
  reader.SeekTo(k);
  vision::Frame f;
  if (!reader.Next(&f)) return std::nullopt;
  std::optional<BoardObservation> best =
      DetectBoardEnlarged(board, f.pixels.data(), f.width, f.height, f.width, det);
  if (!best) return std::nullopt;
  ViewObservation v;
  v.camera = camera;
  v.frame = k;
  v.corner_ids = std::move(best->corner_ids);
  v.pixels = std::move(best->pixels);
  v.image_width = f.width;
  v.image_height = f.height;
  return v;
}

// The world frame board:N is the board lying on the floor, which cameras see steeply and near
// their image border; at low resolution its tags are too small to detect (at 640×480 in the
// demo's lab: ≈ 15 px, turned 45°, so the plain pass loses them to the merged gap squares and the
// dilated one erodes their 2-px cells). When no camera found the board in that frame, each
// camera's frame is searched again enlarged 1.5× and 2× (bilinear), keeping the detection with
// the most corners, its corners mapped back to the original pixels. Only these few frames are
// re-read, after all detection, so nothing depends on scheduling. (Detection's pixel thresholds,
// the homography RMS and the minimum tag edge, then apply in enlarged pixels: 1.5–2× stricter.)
// A timed camera's frames around the instant are searched, and one at which the board lies still
// is taken (StillView).
void RetryWorldFrame(const Board& board, const std::vector<CameraFootage>& footage, int frame,
                     const DetectionOptions& det, DetectionOutput* out) {
  for (int c = 0; c < static_cast<int>(footage.size()); ++c) {
    vision::FrameReader reader(footage[c].path);
    std::optional<ViewObservation> found;
    if (!out->timing[c]) {
      if (frame < out->frames[c]) found = DetectEnlargedAt(board, reader, frame, c, det);
    } else {
      // A timed camera: of the two frames around the instant, the nearer first, one at which
      // the board lies still (StillView: the frame beyond it agrees) — the world frame's board
      // lies on the floor, and the frame before the instant may show it being laid down.
      const double p = out->timing[c]->FrameAt(frame, out->fps[c]);
      const int lo = static_cast<int>(std::floor(p));
      std::vector<ViewObservation> seen;
      for (const int k : {lo - 1, lo, lo + 1, lo + 2}) {
        if (k < 0 || k >= out->frames[c]) continue;
        if (std::optional<ViewObservation> v = DetectEnlargedAt(board, reader, k, c, det)) {
          seen.push_back(std::move(*v));
        }
      }
      found = StillView(seen, p);
    }
    if (!found) continue;
    found->frame = frame;
    auto& views = out->views[c];
    const auto at =
        std::lower_bound(views.begin(), views.end(), frame,
                         [](const ViewObservation& a, int value) { return a.frame < value; });
    views.insert(at, std::move(*found));
  }
}

std::string JoinNames(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

json::Json VerdictJson(const CalibrationVerdict& v) {
  json::Json j;
  j["ok"] = v.ok;
  j["reasons"] = v.reasons;
  return j;
}

json::Json CameraReportJson(const CameraCalibrationReport& c) {
  json::Json j;
  j["name"] = c.name;
  j["footage"] = c.footage;
  j["width"] = c.width;
  j["height"] = c.height;
  j["frames"] = c.frames;
  j["container_frames"] = c.container_frames;
  j["constant_frames"] = c.constant_frames;
  j["warnings"] = c.warnings;
  j["frames_searched"] = c.frames_searched;
  j["detections"] = c.detections;
  j["intrinsics_fixed"] = c.intrinsics_fixed;
  j["board_colours_swapped"] = c.board_colours_swapped;
  j["line_delay_us"] = json::Number(1e6 * c.line_delay_s);
  j["line_delay_sd_us"] = json::Number(1e6 * c.line_delay_sd_s);
  j["line_delay_source"] = ToString(c.line_delay_source);
  j["line_delay_note"] = c.line_delay_note;
  j["rms_px"] = json::Number(c.rms_px);
  j["observations"] = c.observations;
  j["views"] = c.views;
  j["intrinsics_rms_px"] = json::Number(c.intrinsics_rms_px);
  j["coverage"] = json::Number(c.coverage);
  j["focal_px"] = json::NumberArray(c.focal_px);
  j["focal_sd_px"] = json::NumberArray(c.focal_sd_px);
  j["principal_px"] = json::NumberArray(c.principal_px);
  j["principal_sd_px"] = json::NumberArray(c.principal_sd_px);
  j["rotation_sd_deg"] = json::Number(c.rotation_sd_deg);
  j["position_sd_mm"] = json::NumberArray(c.position_sd_mm);
  j["verdict"] = VerdictJson(c.verdict);
  return j;
}

// Throws a usage error for no footage, an empty or repeated camera name, threads < 0,
// frame_step < 1, or intrinsics only with fixed intrinsics.
void CheckFootageAndOptions(const std::vector<CameraFootage>& footage,
                            const CalibrateFootageOptions& o) {
  if (footage.empty()) throw Error::Usage("calibration: no camera footage given");
  {
    std::set<std::string> names;
    for (const CameraFootage& f : footage) {
      if (f.name.empty()) throw Error::Usage("calibration: a camera has an empty name");
      if (!names.insert(f.name).second) {
        throw Error::Usage("calibration: camera name '" + f.name + "' given twice");
      }
    }
  }
  if (o.threads < 0) throw Error::Usage("calibration: threads must be ≥ 0");
  if (o.frame_step && *o.frame_step < 1) {
    throw Error::Usage("calibration: frame_step must be ≥ 1");
  }
  if (o.intrinsics_only && o.fixed_intrinsics) {
    throw Error::Usage("calibration: intrinsics only with fixed intrinsics leaves nothing to do");
  }
}

// The fixed intrinsics of camera `f` (its pose reset to identity), checked against its footage
// size w × h (px); a camera there without an image size takes w × h.
Camera FixedCamera(const Rig& fixed_intrinsics, const CameraFootage& f, int w, int h) {
  const auto index = fixed_intrinsics.IndexOf(f.name);
  if (!index) {
    throw Error::BadInput(
        {}, "camera " + f.name + ": not in the fixed intrinsics (cameras there: " + [&] {
          std::vector<std::string> names;
          for (const Camera& cam : fixed_intrinsics.cameras()) {
            names.push_back(cam.name());
          }
          return JoinNames(names);
        }() + ")");
  }
  Camera cam = fixed_intrinsics.camera(*index);
  if (cam.width() == 0 && cam.height() == 0) cam.set_image_size(w, h);
  if (cam.width() != w || cam.height() != h) {
    throw Error::BadInput({}, "camera " + f.name + ": its footage is " + std::to_string(w) + "×" +
                                  std::to_string(h) + " px but the fixed intrinsics are for " +
                                  std::to_string(cam.width()) + "×" + std::to_string(cam.height()) +
                                  " px");
  }
  cam.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  return cam;
}

// Opens every camera's footage (one job each, in footage order) and, with fixed intrinsics,
// fills `fixed` (size n) with each camera's checked against its footage, before any decoding.
std::vector<std::unique_ptr<CameraJob>> OpenFootage(const std::vector<CameraFootage>& footage,
                                                    const CalibrateFootageOptions& o,
                                                    std::vector<Camera>* fixed) {
  const int n = static_cast<int>(footage.size());
  std::vector<std::unique_ptr<CameraJob>> jobs;
  for (int c = 0; c < n; ++c) {
    auto job = std::make_unique<CameraJob>();
    try {
      job->reader = std::make_unique<vision::FrameReader>(footage[c].path);
      job->inspector = std::make_unique<vision::FootageInspector>(footage[c].name, *job->reader);
    } catch (const Error& e) {
      throw NameCamera(e, footage[c].name);
    }
    const int w = job->reader->width(), h = job->reader->height();
    if (o.fixed_intrinsics) (*fixed)[c] = FixedCamera(*o.fixed_intrinsics, footage[c], w, h);
    jobs.push_back(std::move(job));
  }
  return jobs;
}

// Detection in all cameras (DetectAll); when no camera saw the board in the world frame
// `keep_frame` (≥ 0), that frame is searched again enlarged (RetryWorldFrame).
DetectionOutput DetectWithWorldFrame(const Board& board, const std::vector<CameraFootage>& footage,
                                     std::vector<std::unique_ptr<CameraJob>>& jobs,
                                     const CalibrateFootageOptions& o, int threads, int step,
                                     int keep_frame) {
  DetectionOutput det = DetectAll(board, footage, jobs, o, threads, step, keep_frame);
  if (keep_frame >= 0) {
    const int wf = keep_frame;
    const bool seen = std::any_of(det.views.begin(), det.views.end(), [&](const auto& views) {
      return std::any_of(views.begin(), views.end(),
                         [&](const ViewObservation& v) { return v.frame == wf; });
    });
    if (!seen) {
      DetectionOptions d = o.detection;
      d.apriltag.threads = 1;
      RetryWorldFrame(board, footage, wf, d, &det);
    }
  }
  return det;
}

// When some cameras never detected `board`, their footage is searched again, whole, for the
// board with black and white swapped against its file (printed white on black, or the file
// wrongly saying so); returns the cameras found that way (their views fill det's empty ones). A
// second pass after the first, so nothing depends on scheduling.
std::vector<int> RetrySwappedColours(const Board& board, const std::vector<CameraFootage>& footage,
                                     const CalibrateFootageOptions& o, int threads, int step,
                                     int keep_frame, DetectionOutput* det) {
  std::vector<int> blind;
  for (int c = 0; c < static_cast<int>(footage.size()); ++c) {
    if (det->views[c].empty()) blind.push_back(c);
  }
  if (blind.empty()) return {};
  std::vector<CameraFootage> again;
  for (int c : blind) again.push_back(footage[c]);
  CalibrateFootageOptions ao = o;
  ao.fixed_intrinsics.reset();  // checked in the first pass
  ao.progress = nullptr;
  std::vector<Camera> unused(again.size());
  std::vector<std::unique_ptr<CameraJob>> jobs = OpenFootage(again, ao, &unused);
  Board swapped = board;
  swapped.inverted = !board.inverted;
  DetectionOutput found = DetectWithWorldFrame(swapped, again, jobs, ao, threads, step, keep_frame);
  std::vector<int> out;
  for (std::size_t i = 0; i < blind.size(); ++i) {
    if (found.views[i].empty()) continue;
    for (ViewObservation& v : found.views[i]) v.camera = blind[i];
    for (ViewObservation& v : found.neighbours[i]) v.camera = blind[i];
    det->views[blind[i]] = std::move(found.views[i]);
    det->neighbours[blind[i]] = std::move(found.neighbours[i]);
    out.push_back(blind[i]);
  }
  return out;
}

// Throws bad input naming the cameras that never detected the board.
void CheckEveryCameraSawBoard(const Board& board, const std::vector<CameraFootage>& footage,
                              const DetectionOutput& det) {
  const int n = static_cast<int>(footage.size());
  std::vector<std::string> blind;
  for (int c = 0; c < n; ++c) {
    if (det.views[c].empty()) blind.push_back(footage[c].name);
  }
  if (static_cast<int>(blind.size()) == n) {
    throw Error::BadInput({}, "no board found: the " + std::string(ToString(board.type)) +
                                  " board was not detected in any frame of any camera (" +
                                  JoinNames(blind) +
                                  "), as its file describes it nor with black and white swapped");
  }
  if (!blind.empty()) {
    throw Error::BadInput({}, std::string(blind.size() == 1 ? "camera " : "cameras ") +
                                  JoinNames(blind) +
                                  ": the board was never detected in the calibration footage");
  }
}

// One report per camera with its footage, image size (px) and frame and detection counts.
void ReportDetections(const std::vector<CameraFootage>& footage,
                      const std::vector<std::unique_ptr<CameraJob>>& jobs,
                      const DetectionOutput& det, const CalibrateFootageOptions& o,
                      FootageCalibrationResult* result) {
  const int n = static_cast<int>(footage.size());
  result->cameras.resize(n);
  for (int c = 0; c < n; ++c) {
    CameraCalibrationReport& rep = result->cameras[c];
    rep.name = footage[c].name;
    rep.footage = footage[c].path;
    rep.width = jobs[c]->reader->width();
    rep.height = jobs[c]->reader->height();
    rep.frames = det.frames[c];
    rep.container_frames = det.footage[c].container_frames;
    rep.constant_frames = det.footage[c].constant_frames;
    rep.warnings = det.footage[c].warnings;
    result->warnings.insert(result->warnings.end(), rep.warnings.begin(), rep.warnings.end());
    rep.frames_searched = det.searched[c];
    rep.detections = static_cast<int>(det.views[c].size());
    rep.intrinsics_fixed = o.fixed_intrinsics.has_value();
  }
}

// Reports the fixed intrinsics `cameras` (focal length, principal point in px; no RMS or
// coverage: NaN).
void ReportFixedIntrinsics(const std::vector<Camera>& cameras, FootageCalibrationResult* result) {
  const int n = static_cast<int>(cameras.size());
  for (int c = 0; c < n; ++c) {
    CameraCalibrationReport& rep = result->cameras[c];
    rep.intrinsics_rms_px = rep.coverage = std::numeric_limits<double>::quiet_NaN();
    rep.focal_px = {cameras[c].fx(), cameras[c].fy()};
    rep.principal_px = {cameras[c].cx(), cameras[c].cy()};
  }
}

// Calibrates each camera's intrinsics from its views into `cameras` (size n), always on new
// threads, and reports them (px) with their verdicts.
void CalibrateAllIntrinsics(const Board& board, const std::vector<CameraFootage>& footage,
                            const CalibrateFootageOptions& o, int threads,
                            const DetectionOutput& det, std::vector<Camera>* cameras,
                            FootageCalibrationResult* result) {
  const int n = static_cast<int>(footage.size());
  std::vector<IntrinsicsResult> intr(n);
  // Always on new threads: the calling thread has decoded video (and the codec libraries may
  // leave per-thread floating-point state behind), so running some cameras on it and others
  // on new threads would make results depend on the thread count.
  ParallelForOptions parallel;
  parallel.threads = threads;
  parallel.use_calling_thread = false;
  ParallelFor(n, parallel, [&](long first, long last) {
    for (long c = first; c < last; ++c) {
      IntrinsicsOptions io = o.intrinsics;
      io.camera_name = footage[c].name;
      io.camera = static_cast<int>(c);
      io.threads = 1;
      try {
        intr[c] = CalibrateIntrinsics(board, result->cameras[c].width, result->cameras[c].height,
                                      det.views[c], io);
      } catch (const Error& e) {
        if (e.message().rfind("camera " + footage[c].name, 0) == 0) throw;
        throw NameCamera(e, footage[c].name);
      }
    }
  });
  for (int c = 0; c < n; ++c) {
    CameraCalibrationReport& rep = result->cameras[c];
    const IntrinsicsResult& r = intr[c];
    (*cameras)[c] = r.camera;
    rep.rms_px = rep.intrinsics_rms_px = r.rms_px;
    rep.observations = r.corners_used;
    rep.views = r.views_used;
    rep.coverage = r.coverage;
    rep.focal_px = {r.camera.fx(), r.camera.fy()};
    rep.focal_sd_px = {r.stddev.fx, r.stddev.fy};
    rep.principal_px = {r.camera.cx(), r.camera.cy()};
    rep.principal_sd_px = {r.stddev.cx, r.stddev.cy};
    rep.verdict = r.verdict;
    for (const std::string& why : r.verdict.reasons) result->verdict.Fail(rep.name + ": " + why);
  }
}

// Intrinsics only: the rig of `cameras` as calibrated, its RMS (px) pooled over the cameras'
// observations.
void FinishIntrinsicsOnly(const std::vector<Camera>& cameras, FootageCalibrationResult* result) {
  double ss = 0.0;
  long count = 0;
  for (const CameraCalibrationReport& rep : result->cameras) {
    ss += rep.rms_px * rep.rms_px * rep.observations;
    count += rep.observations;
  }
  result->rms_px = count > 0 ? std::sqrt(ss / static_cast<double>(count)) : 0.0;
  result->rig = Rig(cameras);
}

// Words naming the frames nearest to `frame` (one before, one after) in which views `all` saw the
// board, with how many cameras saw it there: "the board is seen nearest in frames 48 (3 cameras)
// and 54 (1 camera)".
std::string NearestBoardFrames(const std::vector<ViewObservation>& all, int frame) {
  std::map<int, int> cameras;  // frame → cameras that saw the board
  for (const ViewObservation& v : all) ++cameras[v.frame];
  std::vector<std::string> near;
  auto say = [&](const std::pair<const int, int>& f) {
    near.push_back(std::to_string(f.first) + " (" + std::to_string(f.second) +
                   (f.second == 1 ? " camera)" : " cameras)"));
  };
  const auto after = cameras.upper_bound(frame);
  if (after != cameras.begin()) say(*std::prev(after));
  if (after != cameras.end()) say(*after);
  if (near.empty()) return "the board is seen in no frame";
  return "the board is seen nearest in frame" + std::string(near.size() > 1 ? "s " : " ") +
         near[0] + (near.size() > 1 ? " and " + near[1] : "");
}

// Whether some rolling-shutter camera (line delay > 0) has views but none with corner
// velocities (stills): its single-camera intrinsics were fitted to a moving board read row by
// row, which no pose of a rigid board explains and which shifts the principal point (by 20–30 px
// on rendered webcam stills); the rig's bundle adjustment, where each frame's board motion is
// fitted from every camera that sees it, refines them.
bool RefinesIntrinsicsForShutter(const std::vector<ViewObservation>& all,
                                 const std::vector<double>& line_delays_s) {
  std::vector<int> views(line_delays_s.size(), 0), moved(line_delays_s.size(), 0);
  for (const ViewObservation& v : all) {
    const auto c = static_cast<std::size_t>(v.camera);
    if (c >= views.size()) continue;
    ++views[c];
    if (!v.velocities_px_s.empty()) ++moved[c];
  }
  for (std::size_t c = 0; c < views.size(); ++c) {
    if (line_delays_s[c] > 0.0 && views[c] > 0 && moved[c] == 0) return true;
  }
  return false;
}

// The extrinsics options for the result's world frame and the cameras' line delays; throws bad
// input when a board world frame is a calibration frame in which no view `all` saw the board.
ExtrinsicsOptions ExtrinsicsFor(const CalibrateFootageOptions& o,
                                const std::vector<ViewObservation>& all,
                                const FootageCalibrationResult& result) {
  ExtrinsicsOptions eo = o.extrinsics;
  eo.threads = 1;
  if (o.fixed_intrinsics) eo.refine_intrinsics = false;
  // Corners not moved to their frame's time (no velocity: stills, or a view without its
  // neighbour) are fitted at their rows' times; with stills of a rolling-shutter camera its
  // intrinsics are refined there too (RefinesIntrinsicsForShutter).
  eo.line_delays_s.clear();
  for (const CameraCalibrationReport& rep : result.cameras) {
    eo.line_delays_s.push_back(rep.line_delay_s);
  }
  if (!o.fixed_intrinsics && RefinesIntrinsicsForShutter(all, eo.line_delays_s)) {
    eo.refine_intrinsics = true;
  }
  if (result.world_frame.kind == WorldFrameSpec::Kind::kCamera) {
    eo.world = ExtrinsicsOptions::WorldFrame::kCamera;
    eo.reference_camera = result.world_frame.index;
  } else {
    eo.world = ExtrinsicsOptions::WorldFrame::kBoardFloorYUp;
    eo.reference_camera = 0;
    eo.world_frame = result.world_frame.index;
    const bool seen = std::any_of(all.begin(), all.end(), [&](const ViewObservation& v) {
      return v.frame == result.world_frame.index;
    });
    if (!seen) {
      throw Error::BadInput({}, "world frame " + ToString(result.world_frame) +
                                    ": no camera detected the board in calibration frame " +
                                    std::to_string(result.world_frame.index) + "; " +
                                    NearestBoardFrames(all, result.world_frame.index) +
                                    " (the world frame is the board lying face up on the floor: "
                                    "choose such a frame, or camera:0)");
    }
  }
  return eo;
}

// Every camera's views of `det`, camera after camera.
std::vector<ViewObservation> AllViews(const DetectionOutput& det) {
  std::vector<ViewObservation> all;
  for (const auto& views : det.views) all.insert(all.end(), views.begin(), views.end());
  return all;
}

// Calibrates the rig's extrinsics from all views, starting from the intrinsics `cameras`, and
// reports the final per-camera RMS (px), pose deviations (°, mm) and refined intrinsics (px).
void CalibrateRigExtrinsics(const Board& board, const CalibrateFootageOptions& o,
                            const std::vector<Camera>& cameras, const DetectionOutput& det,
                            FootageCalibrationResult* result) {
  const int n = static_cast<int>(cameras.size());
  const std::vector<ViewObservation> all = AllViews(det);
  const ExtrinsicsOptions eo = ExtrinsicsFor(o, all, *result);
  ExtrinsicsResult ext;
  try {
    ext = CalibrateExtrinsics(board, cameras, all, eo);
  } catch (const Error& e) {
    // Views paired at the wrong instants leave the adjustment no solution.
    if (e.kind() != Error::Kind::kBadInput || !o.timing.empty() ||
        e.message().find("bundle adjustment failed") == std::string::npos) {
      throw;
    }
    throw Error(e.kind(),
                e.message() +
                    " (if the cameras' calibration videos were started apart, their frames are "
                    "not the same instants: time them first with kinetrace sync "
                    "--calibration-footage)",
                e.file());
  }
  result->intrinsics_refined = eo.refine_intrinsics;
  for (int c = 0; c < n; ++c) {
    CameraCalibrationReport& rep = result->cameras[c];
    const ExtrinsicsCameraReport& e = ext.cameras[c];
    rep.rms_px = e.rms_px;
    rep.observations = e.observations;
    rep.views = e.views;
    rep.rotation_sd_deg = e.rotation_stddev_deg;
    rep.position_sd_mm = e.position_stddev_mm;
    // Intrinsics refined by the bundle adjustment: report the final values (the standard
    // deviations stay those of the single-camera calibration).
    const Camera& final_cam = ext.rig.camera(c);
    rep.focal_px = {final_cam.fx(), final_cam.fy()};
    rep.principal_px = {final_cam.cx(), final_cam.cy()};
  }
  for (const std::string& why : ext.verdict.reasons) result->verdict.Fail(why);
  result->rms_px = ext.rms_px;
  result->rig = ext.rig;
  result->extrinsics = std::move(ext);
}

// Steps 2 and 3 from the views of `det`: intrinsics (unless fixed: `fixed`) and extrinsics
// (unless intrinsics only); the verdict is built anew.
void CalibrateFromViews(const Board& board, const std::vector<CameraFootage>& footage,
                        const CalibrateFootageOptions& o, int threads, const DetectionOutput& det,
                        const std::vector<Camera>& fixed, FootageCalibrationResult* result) {
  result->verdict = {};
  std::vector<Camera> cameras(footage.size());
  if (o.fixed_intrinsics) {
    cameras = fixed;
    ReportFixedIntrinsics(cameras, result);
  } else {
    CalibrateAllIntrinsics(board, footage, o, threads, det, &cameras, result);
  }
  if (o.intrinsics_only) {
    FinishIntrinsicsOnly(cameras, result);
  } else {
    CalibrateRigExtrinsics(board, o, cameras, det, result);
  }
}

using DelaySource = CameraCalibrationReport::LineDelaySource;

// Per camera: the line delay (s per row) the views are moved with, and whether it is estimated.
struct ShutterState {
  std::vector<double> delay_s;
  std::vector<bool> estimating;
};

// Why a camera's footage gives no corner velocities.
std::string NoVelocities(double fps) {
  if (!(fps > 0.0)) return "its footage has no frame rate (an image folder without one given)";
  return "its frames are " + FormatNumber(std::round(1e3 / fps)) +
         " ms apart, too far for the corners' velocities (calibration video at ≥ " +
         FormatNumber(kMinMotionFps) + " fps allows it)";
}

// Gives every view its corners' velocities and every camera its starting line delay (given,
// else 0) and, in its report, where the delay comes from.
ShutterState PrepareRollingShutter(const std::vector<CameraFootage>& footage,
                                   const std::vector<std::unique_ptr<CameraJob>>& jobs,
                                   const CalibrateFootageOptions& o,
                                   const std::vector<Camera>& fixed, DetectionOutput* det,
                                   FootageCalibrationResult* result) {
  const int n = static_cast<int>(footage.size());
  ShutterState state{std::vector<double>(n, 0.0), std::vector<bool>(n, false)};
  for (int c = 0; c < n; ++c) {
    CameraCalibrationReport& rep = result->cameras[c];
    const double fps = FootageFps(*jobs[c]->reader, o);
    const bool video = fps >= kMinMotionFps;
    // A timed camera's views have their velocities from the resampling.
    if (video && !det->timing[c]) FillCornerVelocities(det->neighbours[c], fps, &det->views[c]);
    const auto given = o.line_delays_s.find(footage[c].name);
    const double fixed_delay = o.fixed_intrinsics ? fixed[c].line_delay_s() : 0.0;
    if ((given != o.line_delays_s.end() && given->second != 0.0) || fixed_delay != 0.0) {
      state.delay_s[c] = given != o.line_delays_s.end() ? given->second : fixed_delay;
      rep.line_delay_source = DelaySource::kGiven;
      if (!video) {
        // Stills: no corner is moved; the rig's bundle adjustment fits each frame's board
        // motion instead (ExtrinsicsFor), which intrinsics alone cannot.
        rep.line_delay_s = state.delay_s[c];
        state.delay_s[c] = 0.0;
        if (o.intrinsics_only) {
          rep.line_delay_note = NoVelocities(fps) + ": its corners are not moved for it";
          result->warnings.push_back(footage[c].name + ": the given line delay " +
                                     rep.line_delay_note);
        } else {
          rep.line_delay_note = NoVelocities(fps) +
                                ": each corner is placed at its row's time by the board's "
                                "motion, fitted per frame with the rig";
        }
      }
    } else if (o.rolling_shutter != CalibrateFootageOptions::RollingShutter::kEstimate) {
      rep.line_delay_note = "rolling-shutter estimation is off";
    } else if (o.intrinsics_only) {
      rep.line_delay_note = "intrinsics only: the estimate needs the rig's board poses";
    } else if (!video) {
      rep.line_delay_note = NoVelocities(fps);
    } else {
      state.estimating[c] = true;
    }
    if (state.delay_s[c] != 0.0) rep.line_delay_s = state.delay_s[c];
  }
  return state;
}

// The views of `det` with every camera's corners moved to their frame's time by its delay.
DetectionOutput MovedToFrameTime(const DetectionOutput& det, const std::vector<double>& delay_s) {
  DetectionOutput moved = det;
  for (std::size_t c = 0; c < moved.views.size(); ++c) {
    for (ViewObservation& v : moved.views[c]) MoveToFrameTime(delay_s[c], &v);
  }
  return moved;
}

// One round of line-delay estimates for the cameras still estimated, from the calibration in
// `result` of the views `moved`; the first round decides which cameras have a delay at all.
// True when some delay changed enough to calibrate again.
bool EstimateDelays(const Board& board, const std::vector<CameraFootage>& footage, int round,
                    const DetectionOutput& moved, ShutterState* state,
                    FootageCalibrationResult* result) {
  // s per row: an insignificant first estimate less certain than this is "too little motion".
  constexpr double kMaxSd = 5e-6;
  const std::vector<ViewObservation> all = AllViews(moved);
  bool again = false;
  const std::vector<LineDelayEstimate> estimates =
      EstimateLineDelays(board, *result->extrinsics, all, state->estimating);
  for (std::size_t c = 0; c < footage.size(); ++c) {
    if (!state->estimating[c]) continue;
    CameraCalibrationReport& rep = result->cameras[c];
    const LineDelayEstimate& e = estimates[c];
    const double d = state->delay_s[c] + e.delta_s;
    if (round == 0) {
      const auto micros = [](double seconds) {
        return FormatNumber(std::round(1e8 * seconds) / 100.0);
      };
      const std::string us = micros(e.delta_s) + " ± " + micros(e.sd_s) + " µs per row";
      if (!std::isfinite(e.sd_s)) {
        rep.line_delay_note = "no views of the moving board with its next frame";
      } else if (std::abs(e.delta_s) < 3.0 * e.sd_s && e.sd_s > kMaxSd) {
        rep.line_delay_note = "the board moves too little in its footage for an estimate (" + us +
                              " from " + std::to_string(e.views) + " views)";
      } else if (std::abs(e.delta_s) < 3.0 * e.sd_s) {
        rep.line_delay_source = DelaySource::kNotSignificant;
        rep.line_delay_sd_s = e.sd_s;
        rep.line_delay_note = "global shutter: the estimate " + us + " is not significant";
      } else if (e.delta_s < 0.0) {
        rep.line_delay_note = "its rows seem read out bottom to top (" + us +
                              ", e.g. a camera mounted upside down), which is not modelled";
        result->warnings.push_back(footage[c].name + ": " + rep.line_delay_note);
      }
      if (!rep.line_delay_note.empty()) {
        state->estimating[c] = false;
        continue;
      }
    }
    rep.line_delay_source = DelaySource::kEstimated;
    rep.line_delay_sd_s = e.sd_s;
    rep.line_delay_s = state->delay_s[c] = std::clamp(d, 0.0, 1e-3);
    again = again || std::abs(e.delta_s) > std::max(0.1e-6, 0.25 * e.sd_s);
  }
  return again;
}

// The rolling-shutter rounds: estimate, and while some camera's delay changed, calibrate again
// from the views moved to their frame's time (at most 3 times).
void EstimateRollingShutter(const Board& board, const std::vector<CameraFootage>& footage,
                            const CalibrateFootageOptions& o, int threads,
                            const DetectionOutput& det, const std::vector<Camera>& fixed,
                            DetectionOutput moved, ShutterState* state,
                            FootageCalibrationResult* result) {
  constexpr int kMaxRounds = 3;
  for (int round = 0;; ++round) {
    if (!EstimateDelays(board, footage, round, moved, state, result) || round == kMaxRounds) break;
    moved = MovedToFrameTime(det, state->delay_s);
    CalibrateFromViews(board, footage, o, threads, moved, fixed, result);
    result->rolling_shutter_rounds = round + 1;
  }
}

// Sets every camera's line delay (its report's) in the rig.
void SetLineDelays(FootageCalibrationResult* result) {
  for (std::size_t c = 0; c < result->cameras.size(); ++c) {
    if (result->cameras[c].line_delay_s == 0.0) continue;
    Camera cam = result->rig.camera(c);
    cam.set_line_delay(result->cameras[c].line_delay_s);
    result->rig.set_camera(c, std::move(cam));
  }
}
}  // namespace

std::vector<CameraFootage> FootageNamedAfterPaths(const std::vector<std::string>& paths) {
  namespace fs = std::filesystem;
  std::vector<CameraFootage> footage;
  std::set<std::string> names;
  bool usable = true;
  for (const std::string& p : paths) {
    fs::path path(p);
    while (!path.empty() && path.filename().empty()) path = path.parent_path();  // "dir/"
    std::error_code ec;
    const std::string name =
        fs::is_directory(path, ec) ? path.filename().string() : path.stem().string();
    usable = usable && !name.empty() && names.insert(name).second;
    footage.push_back({name, p});
  }
  if (!usable) {
    for (std::size_t i = 0; i < footage.size(); ++i) footage[i].name = "cam_" + std::to_string(i);
  }
  return footage;
}

WorldFrameSpec ParseWorldFrame(std::string_view text) {
  WorldFrameSpec spec;
  std::string_view rest;
  if (text.rfind("camera:", 0) == 0) {
    spec.kind = WorldFrameSpec::Kind::kCamera;
    rest = text.substr(7);
  } else if (text.rfind("board:", 0) == 0) {
    spec.kind = WorldFrameSpec::Kind::kBoard;
    rest = text.substr(6);
  } else {
    throw Error::Usage("world frame '" + std::string(text) +
                       "' must be board:<frame> or camera:<index>, e.g. board:0 or camera:0");
  }
  int value = -1;
  const auto r = std::from_chars(rest.data(), rest.data() + rest.size(), value);
  if (rest.empty() || r.ec != std::errc() || r.ptr != rest.data() + rest.size() || value < 0) {
    throw Error::Usage("world frame '" + std::string(text) +
                       "': the index must be a non-negative integer");
  }
  spec.index = value;
  return spec;
}

std::string ToString(const WorldFrameSpec& spec) {
  return std::string(spec.kind == WorldFrameSpec::Kind::kCamera ? "camera:" : "board:") +
         std::to_string(spec.index);
}

FootageCalibrationResult CalibrateFootage(const Board& board,
                                          const std::vector<CameraFootage>& footage,
                                          const CalibrateFootageOptions& options) {
  const CalibrateFootageOptions& o = options;
  const auto t0 = Clock::now();
  const int n = static_cast<int>(footage.size());
  CheckFootageAndOptions(footage, o);
  const int threads = ResolveThreads(o.threads);
  FootageCalibrationResult result;
  result.world_frame = o.world_frame.value_or(WorldFrameSpec{});
  if (!o.intrinsics_only && result.world_frame.kind == WorldFrameSpec::Kind::kCamera &&
      result.world_frame.index >= n) {
    throw Error::Usage("world frame " + ToString(result.world_frame) + ": there are only " +
                       std::to_string(n) + " cameras");
  }
  board.Validate();

  // Open the footage and check it against the fixed intrinsics before any decoding.
  std::vector<Camera> fixed(n);
  std::vector<std::unique_ptr<CameraJob>> jobs = OpenFootage(footage, o, &fixed);

  // 1. Detection.
  const int step = o.frame_step.value_or(1);
  const int keep_frame =
      !o.intrinsics_only && result.world_frame.kind == WorldFrameSpec::Kind::kBoard
          ? result.world_frame.index
          : -1;
  result.frame_step = step;
  DetectionOutput det = DetectWithWorldFrame(board, footage, jobs, o, threads, step, keep_frame);
  const std::vector<int> swapped =
      RetrySwappedColours(board, footage, o, threads, step, keep_frame, &det);
  result.detection_seconds = SecondsSince(t0);
  const auto t1 = Clock::now();
  CheckEveryCameraSawBoard(board, footage, det);
  ReportDetections(footage, jobs, det, o, &result);
  for (int c : swapped) {
    result.cameras[c].board_colours_swapped = true;
    result.warnings.push_back(
        footage[c].name + ": the board was found only with black and white swapped (" +
        (board.inverted ? "printed black on white" : "printed white on black") +
        "): set inverted = " + (board.inverted ? "false" : "true") +
        " in the board file to skip the first search");
  }

  // 2–3. Intrinsics and extrinsics, from corners moved to their frame's time by given line
  // delays; then the rolling-shutter rounds.
  ShutterState shutter = PrepareRollingShutter(footage, jobs, o, fixed, &det, &result);
  DetectionOutput moved = MovedToFrameTime(det, shutter.delay_s);
  CalibrateFromViews(board, footage, o, threads, moved, fixed, &result);
  if (std::find(shutter.estimating.begin(), shutter.estimating.end(), true) !=
      shutter.estimating.end()) {
    EstimateRollingShutter(board, footage, o, threads, det, fixed, std::move(moved), &shutter,
                           &result);
  }
  SetLineDelays(&result);
  result.calibration_seconds = SecondsSince(t1);
  return result;
}

std::map<std::string, double> LineDelaysOf(const Rig& rig) {
  std::map<std::string, double> delays;
  for (const Camera& cam : rig.cameras()) {
    if (cam.line_delay_s() != 0.0) delays[cam.name()] = cam.line_delay_s();
  }
  return delays;
}

const char* ToString(CameraCalibrationReport::LineDelaySource source) {
  switch (source) {
    case CameraCalibrationReport::LineDelaySource::kEstimated:
      return "estimated";
    case CameraCalibrationReport::LineDelaySource::kGiven:
      return "given";
    case CameraCalibrationReport::LineDelaySource::kNotSignificant:
      return "not significant";
    case CameraCalibrationReport::LineDelaySource::kNotEstimated:
      return "not estimated";
  }
  return "?";
}

std::vector<CameraFootage> SessionCalibrationFootage(const Session& session) {
  if (session.board_file.empty()) {
    throw Error::BadInput(session.path,
                          "no calibration board: add board = \"board.toml\" to [calibration]");
  }
  std::vector<CameraFootage> footage;
  for (const SessionCamera& cam : session.cameras) {
    if (cam.calibration.empty()) {
      throw Error::BadInput(session.path,
                            "camera " + cam.name + " has no calibration footage (calibration = …)");
    }
    footage.push_back({cam.name, cam.calibration});
  }
  return footage;
}

FootageBoardViews DetectFootageBoards(const Board& board, const std::vector<CameraFootage>& footage,
                                      const CalibrateFootageOptions& options) {
  const auto t0 = Clock::now();
  CalibrateFootageOptions o = options;
  o.timing.clear();
  o.fixed_intrinsics.reset();
  o.line_delays_s.clear();
  o.rolling_shutter = CalibrateFootageOptions::RollingShutter::kOff;
  CheckFootageAndOptions(footage, o);
  board.Validate();
  std::vector<Camera> unused(footage.size());
  std::vector<std::unique_ptr<CameraJob>> jobs = OpenFootage(footage, o, &unused);
  DetectionOutput det =
      DetectAll(board, footage, jobs, o, ResolveThreads(o.threads), o.frame_step.value_or(1), -1);
  FootageBoardViews out;
  out.views = std::move(det.views);
  out.frames = det.frames;
  out.fps = det.fps;
  for (const auto& j : jobs) {
    out.width.push_back(j->reader->width());
    out.height.push_back(j->reader->height());
  }
  out.seconds = SecondsSince(t0);
  return out;
}

FootageCalibrationResult CalibrateSession(const Session& session,
                                          const CalibrateFootageOptions& options) {
  const std::vector<CameraFootage> footage = SessionCalibrationFootage(session);
  CalibrateFootageOptions o = options;
  for (const SessionCamera& cam : session.cameras) {
    const FootageTiming t{cam.calibration_frame_offset, cam.calibration_time_offset_s,
                          cam.rate_ratio};
    if (!t.IsIdentity()) o.timing.emplace(cam.name, t);
  }
  if (!o.frame_step) o.frame_step = session.calibration_frame_step;
  if (!(o.frame_rate_hz > 0.0)) o.frame_rate_hz = session.fps;
  std::vector<std::string> warnings;
  if (!session.calibration_file.empty() && std::filesystem::exists(session.calibration_file)) {
    try {
      for (const auto& [name, delay] :
           LineDelaysOf(ReadCalibrationToml(session.calibration_file))) {
        o.line_delays_s.emplace(name, delay);
      }
    } catch (const Error& e) {
      warnings.push_back("the session's calibration file gives no rolling-shutter line delays: " +
                         e.message());
    }
  }
  if (!o.world_frame) {
    try {
      o.world_frame = ParseWorldFrame(session.world_frame);
    } catch (const Error& e) {
      throw Error::BadInput(session.path, e.message());
    }
  }
  const Board board = ReadBoardToml(session.board_file);
  FootageCalibrationResult r = CalibrateFootage(board, footage, o);
  r.warnings.insert(r.warnings.end(), warnings.begin(), warnings.end());
  return r;
}

std::string SerializeCalibrationReport(const FootageCalibrationResult& r) {
  json::Json j;
  j["world_frame"] = ToString(r.world_frame);
  j["frame_step"] = r.frame_step;
  j["rolling_shutter_rounds"] = r.rolling_shutter_rounds;
  j["intrinsics_only"] = !r.extrinsics;
  j["intrinsics_refined"] = r.intrinsics_refined;
  j["rms_px"] = json::Number(r.rms_px);
  j["cameras"] = json::Json::array();
  for (const CameraCalibrationReport& c : r.cameras) j["cameras"].push_back(CameraReportJson(c));
  j["verdict"] = VerdictJson(r.verdict);
  j["warnings"] = r.warnings;
  return json::ToText(j);
}

void WriteCalibrationReport(const std::string& path, const FootageCalibrationResult& result) {
  WriteFileAtomically(path, SerializeCalibrationReport(result));
}

}  // namespace kt::calib
