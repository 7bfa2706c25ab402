#include "kinetrace/reconstruct/reconstruction.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <unordered_map>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/parallel.h"
#include "kinetrace/vision/footage.h"
#include "kinetrace/vision/footage_check.h"
#include "kinetrace/vision/tag_template_refine.h"
#include "kinetrace/vision/tag_tracker.h"
#include "retime_internal.h"
#include "tag_centre.h"

namespace kt::reconstruct {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The exposure times of a camera's trial frames: the time_s column (seconds) of a CSV table,
// one row per frame; kt::Error (kBadInput naming the file) when the column is missing or a time
// is not finite or not after the previous one.
std::vector<double> ReadTimestamps(const std::string& path) {
  const Table t = ReadCsvTable(path);
  const auto col = t.FindColumn("time_s");
  if (!col) throw Error::BadInput(path, "timestamps need a column time_s");
  std::vector<double> out(t.num_rows());
  for (std::size_t k = 0; k < out.size(); ++k) {
    out[k] = t.values(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(*col));
    if (!std::isfinite(out[k]) || (k > 0 && !(out[k] > out[k - 1]))) {
      throw Error::BadInput(path, "timestamp of frame " + std::to_string(k) +
                                      " is missing or not after the previous one");
    }
  }
  return out;
}

// The whole-pattern fit's options for camera `cam` (its pinhole intrinsics, px, OpenCV's
// convention as its images): `base` with fit_bend also set by options.fit_tag_bend.
vision::TemplateRefineOptions CameraTemplateFit(const vision::TemplateRefineOptions& base,
                                                const ReconstructOptions& options,
                                                const Camera& cam) {
  vision::TemplateRefineOptions fit = base;
  fit.fit_bend = fit.fit_bend || options.fit_tag_bend;
  fit.camera_fx = cam.fx();
  fit.camera_fy = cam.fy();
  fit.camera_cx = cam.cx();
  fit.camera_cy = cam.cy();
  return fit;
}

// Every frame of one camera's footage (`cam`, its calibration), in order: tracked (TagTracker)
// or detected per frame with the optional whole-pattern fit. Every frame also goes to
// `inspector`; `done` counts the frames read.
std::vector<std::vector<vision::TagDetection>> DetectCameraFootage(
    vision::FrameReader* reader, const Camera& cam, const MarkerMap& map,
    const ReconstructOptions& options, vision::FootageInspector* inspector,
    std::atomic<long>* done) {
  std::vector<std::vector<vision::TagDetection>> out;
  vision::Frame frame;
  if (options.track_tags) {
    vision::TagTrackerOptions tracking = options.tracking;
    tracking.template_fit = CameraTemplateFit(tracking.template_fit, options, cam);
    vision::TagTracker tracker(map.family, tracking);
    while (reader->Next(&frame)) {
      inspector->Add(frame);
      out.push_back(tracker.Track(frame.pixels.data(), frame.width, frame.height, frame.width));
      ++*done;
    }
  } else {
    vision::AprilTagDetector detector(map.family, options.detection);
    std::optional<vision::TagTemplateRefiner> refiner;
    if (options.template_refine && options.detection.refine_corners &&
        vision::TagTemplateRefiner::Supports(map.family)) {
      refiner.emplace(map.family, CameraTemplateFit({}, options, cam));
    }
    while (reader->Next(&frame)) {
      inspector->Add(frame);
      std::vector<vision::TagDetection> tags =
          detector.Detect(frame.pixels.data(), frame.width, frame.height, frame.width);
      if (refiner) {
        // The whole-pattern fit; a tag whose fit ran but was rejected is dropped (see
        // vision::TemplateFitOutcome), as in TagTracker.
        std::vector<vision::TagDetection> kept;
        kept.reserve(tags.size());
        for (vision::TagDetection& t : tags) {
          vision::TemplateRefineStats st;
          const vision::TemplateFitOutcome outcome = refiner->RefineDetection(
              frame.pixels.data(), frame.width, frame.height, frame.width, t.id, &t.corners, &st);
          if (outcome == vision::TemplateFitOutcome::kRejected) continue;
          if (outcome == vision::TemplateFitOutcome::kFitted) {
            t.centre_offset_px = st.centre_offset_px;
          }
          kept.push_back(std::move(t));
        }
        tags = std::move(kept);
      }
      out.push_back(std::move(tags));
      ++*done;
    }
  }
  return out;
}

}  // namespace

MarkerMap MarkerMap::FromSession(const Session& s) {
  MarkerMap m;
  m.family = s.tag_family;
  m.tag_size_m = s.tag_size_m;
  m.centre = s.landmarks != "corners";
  m.corners = s.landmarks != "centre";
  m.tags = s.tags;
  return m;
}

std::vector<std::string> MarkerMap::LandmarkNames() const {
  std::vector<std::string> names;
  for (const SessionTag& t : tags) {
    const std::string base = t.segment + "_" + std::to_string(t.id) + "_";
    if (centre) names.push_back(base + "c");
    if (corners) {
      for (int k = 0; k < 4; ++k) names.push_back(base + std::to_string(k));
    }
  }
  return names;
}

int MarkerMap::TagIndex(int id) const {
  for (std::size_t i = 0; i < tags.size(); ++i) {
    if (tags[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

std::vector<std::vector<vision::TagDetection>> ResampleDetections(
    const std::vector<std::vector<vision::TagDetection>>& camera_frames,
    const std::vector<double>& frame_times_s, double fps, int frames, double max_gap_s, long* lost,
    double line_delay_s, int image_height) {
  if (!(fps > 0.0) || !std::isfinite(fps) || frames < 0 || !std::isfinite(max_gap_s)) {
    throw Error::Usage("ResampleDetections: fps must be positive, max_gap_s finite, frames ≥ 0");
  }
  if (!std::isfinite(line_delay_s) || line_delay_s < 0.0 ||
      (line_delay_s > 0.0 && image_height <= 0)) {
    throw Error::Usage(
        "ResampleDetections: the line delay must be finite and ≥ 0, with the image height");
  }
  const double middle_row = 0.5 * (image_height - 1);
  const int n = static_cast<int>(camera_frames.size());
  if (static_cast<int>(frame_times_s.size()) != n) {
    throw Error::Usage("ResampleDetections: " + std::to_string(frame_times_s.size()) +
                       " frame times for " + std::to_string(n) + " frames");
  }
  for (int k = 0; k < n; ++k) {
    if (!std::isfinite(frame_times_s[k]) || (k > 0 && !(frame_times_s[k] > frame_times_s[k - 1]))) {
      throw Error::Usage(
          "ResampleDetections: frame times must be finite and strictly increasing "
          "(frame " +
          std::to_string(k) + ")");
    }
  }
  std::vector<std::vector<vision::TagDetection>> out(static_cast<std::size_t>(frames));
  if (n == 0) return out;
  if (max_gap_s <= 0.0) {  // 2.5 median frame intervals: one dropped frame is bridged
    if (n < 2) {
      max_gap_s = 1.0;  // a single frame: only its own time is placed (exact hit)
    } else {
      std::vector<double> d(n - 1);
      for (int k = 0; k + 1 < n; ++k) d[k] = frame_times_s[k + 1] - frame_times_s[k];
      std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
      max_gap_s = 2.5 * d[d.size() / 2];
    }
  }
  // Each tag's detections by camera frame (the first of an id a frame reports twice).
  std::unordered_map<int, std::vector<const vision::TagDetection*>> track;
  for (int k = 0; k < n; ++k) {
    for (const vision::TagDetection& d : camera_frames[k]) {
      auto& t = track[d.id];
      if (t.empty()) t.assign(n, nullptr);
      if (t[k] == nullptr) t[k] = &d;
    }
  }
  auto time = [&](int k) { return frame_times_s[k]; };
  long missing = 0;
  std::vector<int> done;  // ids placed in the current reference frame
  for (int f = 0; f < frames; ++f) {
    const double T = f / fps;
    // The camera frame at or just before T; tags seen there, or (at its exact time) in the next.
    const int i0 =
        static_cast<int>(std::upper_bound(frame_times_s.begin(), frame_times_s.end(), T) -
                         frame_times_s.begin()) -
        1;
    done.clear();
    for (int side = 0; side < 2; ++side) {
      const int k = i0 + side;
      if (k < 0 || k >= n) continue;
      for (const vision::TagDetection& d : camera_frames[k]) {
        if (std::find(done.begin(), done.end(), d.id) != done.end()) continue;
        done.push_back(d.id);
        const auto& t = track.at(d.id);
        vision::TagDetection r = d;
        bool ok = true;
        for (int c = 0; c < 5 && ok; ++c) {  // 4 corners, then the centre
          auto at = [&](int j) -> const Eigen::Vector2d* {
            if (j < 0 || j >= n || t[j] == nullptr) return nullptr;
            return c < 4 ? &t[j]->corners[c] : &t[j]->centre;
          };
          Eigen::Vector2d* out_px = c < 4 ? &r.corners[c] : &r.centre;
          if (line_delay_s == 0.0) {
            ok = internal::InterpolateTrackAt(at, time, i0, T, max_gap_s, out_px);
            continue;
          }
          // Rolling shutter: each sample at the time its row was exposed.
          auto row_time = [&](int j) {
            const Eigen::Vector2d* p = at(j);
            return frame_times_s[j] + (p ? (p->y() - middle_row) * line_delay_s : 0.0);
          };
          int j0 = i0;
          if (j0 >= 0 && at(j0) && row_time(j0) > T && j0 > 0 && at(j0 - 1)) --j0;
          if (j0 + 1 < n && at(j0 + 1) && row_time(j0 + 1) <= T) ++j0;
          ok = internal::InterpolateTrackAt(at, row_time, j0, T, max_gap_s, out_px);
        }
        if (ok) {
          out[f].push_back(r);
        } else if (side == 0) {  // (a tag first seen in the next frame just starts later)
          ++missing;
        }
      }
    }
  }
  if (lost != nullptr) *lost = missing;
  return out;
}

long RetimeDetections(FrameDetections* detections, int camera, double time_offset_s, double fps) {
  if (!(fps > 0.0) || !std::isfinite(fps) || !std::isfinite(time_offset_s)) {
    throw Error::Usage("RetimeDetections: fps must be positive and the time offset finite");
  }
  const int nf = static_cast<int>(detections->size());
  for (const auto& frame : *detections) {
    if (camera < 0 || camera >= static_cast<int>(frame.size())) {
      throw Error::Usage("RetimeDetections: camera " + std::to_string(camera) + " out of range");
    }
  }
  if (time_offset_s == 0.0 || nf == 0) return 0;
  std::vector<std::vector<vision::TagDetection>> column(nf);
  std::vector<double> times(nf);
  for (int f = 0; f < nf; ++f) {
    column[f] = std::move((*detections)[f][camera]);
    times[f] = f / fps + time_offset_s;
  }
  long lost = 0;
  auto resampled = ResampleDetections(column, times, fps, nf, 0.0, &lost);
  for (int f = 0; f < nf; ++f) (*detections)[f][camera] = std::move(resampled[f]);
  return lost;
}

namespace {

// Triangulates frame after frame into one ReconstructionResult: the landmarks (metres), the
// observation records with their residuals and the summary counts.
class FrameTriangulator {
 public:
  FrameTriangulator(const Rig& rig, const std::vector<std::string>& names, int frames, double fps,
                    const TriangulationOptions& options)
      : rig_(rig), tri_(rig, options), nl_(static_cast<int>(names.size())) {
    if (!(fps > 0.0)) throw Error::Usage("reconstruct: fps must be positive");
    out_.landmarks = MarkerTrajectories(frames, names, TimeBase::Constant(fps));
    out_.landmarks.set_source_unit(LengthUnit::kMetre);
    out_.angle_deg.assign(static_cast<std::size_t>(frames) * nl_, kNaN);
    out_.summary.frames = frames;
    out_.summary.landmarks = nl_;
    out_.summary.detections_per_camera.assign(rig.size(), 0);
  }

  long& detections(int camera) { return out_.summary.detections_per_camera[camera]; }

  // Triangulates frame f from obs[l], the observations of landmark l (reordered by camera).
  void Frame(int f, std::vector<std::vector<Observation2D>>* obs) {
    for (int l = 0; l < nl_; ++l) {
      std::vector<Observation2D>& o = (*obs)[l];
      if (o.empty()) continue;
      const TriangulatedPoint p = tri_.Triangulate(o);
      std::sort(o.begin(), o.end(),
                [](const Observation2D& a, const Observation2D& b) { return a.camera < b.camera; });
      for (const Observation2D& ob : o) Record(f, l, ob, p);
      if (!p.valid) continue;
      out_.landmarks.SetSample(f, l, p.position, p.ray_distance_m, p.camera_mask);
      out_.angle_deg[static_cast<std::size_t>(f) * nl_ + l] = p.angle_deg;
      rms_.push_back(p.rms_px);
      ++valid_;
    }
  }

  ReconstructionResult Finish() {
    const double samples = static_cast<double>(out_.summary.frames) * nl_;
    out_.summary.valid_fraction = samples > 0 ? static_cast<double>(valid_) / samples : 0.0;
    if (!rms_.empty()) {
      std::nth_element(rms_.begin(), rms_.begin() + rms_.size() / 2, rms_.end());
      out_.summary.median_rms_px = rms_[rms_.size() / 2];
    }
    out_.summary.seconds_triangulate =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
    return std::move(out_);
  }

 private:
  void Record(int f, int l, const Observation2D& o, const TriangulatedPoint& p) {
    ObservationRecord r;
    r.frame = f;
    r.landmark = l;
    r.camera = o.camera;
    r.pixel = o.pixel;
    if (p.valid) {
      const auto used = std::find(p.cameras.begin(), p.cameras.end(), o.camera);
      r.used = used != p.cameras.end();
      if (r.used) {
        r.residual = p.residuals[used - p.cameras.begin()];
      } else if (const auto px = rig_.camera(o.camera).Project(p.position)) {
        r.residual = o.pixel - *px;
        ++out_.summary.dropped_observations;
      }
    }
    out_.observations.push_back(r);
  }

  const Rig& rig_;
  const Triangulator tri_;
  const int nl_;
  const std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  ReconstructionResult out_;
  std::vector<double> rms_;
  long valid_ = 0;
};

}  // namespace

ReconstructionResult TriangulateDetections(const Rig& rig, const MarkerMap& map,
                                           const FrameDetections& detections, double fps,
                                           const TriangulationOptions& options) {
  const int nf = static_cast<int>(detections.size());
  const int nc = static_cast<int>(rig.size());
  const std::vector<std::string> names = map.LandmarkNames();
  const int per_tag = map.landmarks_per_tag();
  std::unordered_map<int, int> tag_index;
  for (std::size_t i = 0; i < map.tags.size(); ++i) tag_index[map.tags[i].id] = static_cast<int>(i);

  FrameTriangulator frames(rig, names, nf, fps, options);
  std::vector<std::vector<Observation2D>> obs(names.size());
  for (int f = 0; f < nf; ++f) {
    for (auto& o : obs) o.clear();
    const auto& per_camera = detections[f];
    for (int c = 0; c < nc && c < static_cast<int>(per_camera.size()); ++c) {
      for (const vision::TagDetection& d : per_camera[c]) {
        const auto it = tag_index.find(d.id);
        if (it == tag_index.end()) continue;
        ++frames.detections(c);
        int l = it->second * per_tag;
        if (map.centre) {
          Eigen::Vector2d centre;
          if (internal::TagCentre(rig.camera(c), d, &centre)) obs[l].push_back({c, centre});
          ++l;
        }
        if (map.corners) {
          for (int k = 0; k < 4; ++k) obs[l + k].push_back({c, d.corners[k]});
        }
      }
    }
    frames.Frame(f, &obs);
  }
  return frames.Finish();
}

ReconstructionResult TriangulateObservations(const Rig& rig, const std::vector<std::string>& names,
                                             int frames,
                                             const std::vector<LandmarkObservation>& observations,
                                             double fps, const TriangulationOptions& options) {
  if (frames < 0) throw Error::Usage("reconstruct: frames must be ≥ 0");
  const int nl = static_cast<int>(names.size());
  const int nc = static_cast<int>(rig.size());
  std::vector<std::size_t> order(observations.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    const LandmarkObservation& o = observations[i];
    if (o.frame < 0 || o.frame >= frames || o.landmark < 0 || o.landmark >= nl ||
        o.observation.camera < 0 || o.observation.camera >= nc) {
      throw Error::Usage("TriangulateObservations: observation " + std::to_string(i) +
                         " has a frame, landmark or camera out of range");
    }
    order[i] = i;
  }
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return observations[a].frame < observations[b].frame;
  });
  FrameTriangulator triangulator(rig, names, frames, fps, options);
  std::vector<std::vector<Observation2D>> obs(names.size());
  std::size_t next = 0;
  for (int f = 0; f < frames; ++f) {
    for (auto& o : obs) o.clear();
    for (; next < order.size() && observations[order[next]].frame == f; ++next) {
      const LandmarkObservation& o = observations[order[next]];
      obs[o.landmark].push_back(o.observation);
      ++triangulator.detections(o.observation.camera);
    }
    triangulator.Frame(f, &obs);
  }
  return triangulator.Finish();
}

namespace {

using PerCameraDetections = std::vector<std::vector<std::vector<vision::TagDetection>>>;

// Each session camera's index in the rig; throws bad input for a camera not in the calibration
// or without trial footage.
std::vector<int> RigIndices(const Session& session, const Rig& rig) {
  const int nc = static_cast<int>(session.cameras.size());
  std::vector<int> rig_index(nc);
  for (int c = 0; c < nc; ++c) {
    const auto i = rig.IndexOf(session.cameras[c].name);
    if (!i) {
      throw Error::BadInput(session.path,
                            "camera '" + session.cameras[c].name + "' is not in the calibration");
    }
    rig_index[c] = static_cast<int>(*i);
    if (session.cameras[c].trial.empty()) {
      throw Error::BadInput(session.path,
                            "camera '" + session.cameras[c].name + "' has no trial footage");
    }
  }
  return rig_index;
}

// Exposure times (s) per session camera from its timestamp file (empty without one), read
// before the detection so that a bad file fails at once.
std::vector<std::vector<double>> ReadSessionTimestamps(const Session& session) {
  const int nc = static_cast<int>(session.cameras.size());
  std::vector<std::vector<double>> times(nc);
  for (int c = 0; c < nc; ++c) {
    const SessionCamera& sc = session.cameras[c];
    if (sc.timestamps.empty()) continue;
    if (sc.frame_offset != 0) {
      throw Error::BadInput(
          session.path, "camera '" + sc.name + "': timestamps and frame_offset exclude each other");
    }
    times[c] = ReadTimestamps(sc.timestamps);
  }
  return times;
}

// Opens each session camera's trial footage, checked against the calibrated image size (px);
// adds the frame counts to `total`.
std::vector<vision::FrameReader> OpenTrialFootage(const Session& session, const Rig& rig,
                                                  const std::vector<int>& rig_index, long* total) {
  const int nc = static_cast<int>(session.cameras.size());
  std::vector<vision::FrameReader> readers;
  for (int c = 0; c < nc; ++c) {
    readers.emplace_back(session.cameras[c].trial);
    const Camera& cam = rig.camera(rig_index[c]);
    if ((cam.width() > 0 && readers[c].width() != cam.width()) ||
        (cam.height() > 0 && readers[c].height() != cam.height())) {
      throw Error::BadInput(session.cameras[c].trial,
                            "camera '" + cam.name() + "': footage is " +
                                std::to_string(readers[c].width()) + "×" +
                                std::to_string(readers[c].height()) + " but the calibration says " +
                                std::to_string(cam.width()) + "×" + std::to_string(cam.height()));
    }
    *total += std::max(0, readers[c].frame_count());
  }
  return readers;
}

// Detects the tags per camera (cameras in parallel; each camera's frames in order), reporting
// progress against `total` frames; session camera c is rig camera rig_index[c] (its intrinsics
// for the whole-pattern fit); `checks` receives each camera's footage check
// (vision::FootageInspector over the same decode pass; its errors are thrown in camera order).
PerCameraDetections DetectTrialFootage(const Session& session, const Rig& rig,
                                       const std::vector<int>& rig_index, const MarkerMap& map,
                                       const ReconstructOptions& options,
                                       std::vector<vision::FrameReader>& readers, long total,
                                       std::vector<vision::FootageCheck>* checks) {
  const int nc = static_cast<int>(readers.size());
  PerCameraDetections per_camera(nc);
  std::vector<vision::FootageInspector> inspectors;
  for (int c = 0; c < nc; ++c) inspectors.emplace_back(session.cameras[c].name, readers[c]);
  std::atomic<long> done{0};
  ParallelForOptions parallel;
  parallel.threads = options.threads;
  if (options.progress) parallel.poll = [&]() { options.progress(done.load(), total); };
  try {
    ParallelFor(nc, parallel, [&](long first, long last) {
      for (long c = first; c < last; ++c) {
        per_camera[c] = DetectCameraFootage(&readers[c], rig.camera(rig_index[c]), map, options,
                                            &inspectors[c], &done);
      }
    });
  } catch (const std::exception& e) {
    throw Error::BadInput(session.path, std::string("detection failed: ") + e.what());
  }
  if (options.progress) options.progress(done.load(), done.load());
  checks->clear();
  for (int c = 0; c < nc; ++c) checks->push_back(inspectors[c].Finish());
  return per_camera;
}

// Throws bad input naming the camera when a frame_offset is not within ± its `frames` trial
// frames (frames > 0).
void CheckFrameOffsetBound(const Session& session, int c, int frames) {
  const SessionCamera& sc = session.cameras[c];
  if (frames > 0 && std::abs(static_cast<long>(sc.frame_offset)) >= frames) {
    throw Error::BadInput(session.path, "camera '" + sc.name + "': frame_offset " +
                                            std::to_string(sc.frame_offset) + " is beyond its " +
                                            std::to_string(frames) + " trial frames");
  }
}

// Cross-camera checks of the decoded footage: distinct footage, frame_offset within the
// footage, lengths that agree on the reference clock (timestamps spans for cameras with
// timestamps, else frame counts) and, per camera, at least half of its reference frames (or of
// the others', when shorter) overlapping the other cameras'. `times`: as ReferenceFrames leaves
// them (a timestamp camera's exposure times on the reference clock, s, one per decoded frame).
void CheckSessionFootage(const Session& session, const std::vector<std::vector<double>>& times,
                         std::vector<vision::FootageCheck>* checks) {
  vision::CheckDistinctFootage(*checks);
  const int nc = static_cast<int>(checks->size());
  std::vector<double> spans(nc), begin(nc), end(nc);
  for (int c = 0; c < nc; ++c) {
    const SessionCamera& sc = session.cameras[c];
    const int n = (*checks)[c].frames;
    if (!sc.timestamps.empty()) {
      const std::vector<double>& t = times[c];
      begin[c] = t.front() * session.fps;
      end[c] = t.back() * session.fps + 1.0;
    } else {
      CheckFrameOffsetBound(session, c, n);
      begin[c] = -sc.frame_offset + sc.time_offset_s * session.fps;
      end[c] = begin[c] + n / sc.rate_ratio;
    }
    spans[c] = end[c] - begin[c];
  }
  vision::CheckFrameSpans(spans, checks);
  if (nc < 2) return;
  for (int c = 0; c < nc; ++c) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int o = 0; o < nc; ++o) {
      if (o == c) continue;
      lo = std::min(lo, begin[o]);
      hi = std::max(hi, end[o]);
    }
    const double overlap = std::max(0.0, std::min(end[c], hi) - std::max(begin[c], lo));
    if (overlap < 0.5 * std::min(spans[c], hi - lo)) {
      const SessionCamera& sc = session.cameras[c];
      const std::string how = sc.timestamps.empty()
                                  ? "frame_offset " + std::to_string(sc.frame_offset)
                                  : "its timestamps";
      throw Error::BadInput(
          session.path, "camera '" + sc.name + "': " + how + " leaves " +
                            std::to_string(static_cast<long>(std::lround(overlap))) + " of its " +
                            std::to_string((*checks)[c].frames) +
                            " frames overlapping the other cameras' (at least half must)");
    }
  }
}

// The number of reference frames covered by the cameras (≥ 0); turns `times` into each
// resampled camera's frame exposure times on the reference clock (s): its timestamps plus its
// time offset, or its frame times shifted by a sub-frame time offset (left empty without).
int ReferenceFrames(const Session& session, const PerCameraDetections& per_camera,
                    std::vector<std::vector<double>>* times) {
  const int nc = static_cast<int>(per_camera.size());
  int frames = 0, longest = 0;
  for (int c = 0; c < nc; ++c) longest = std::max(longest, static_cast<int>(per_camera[c].size()));
  for (int c = 0; c < nc; ++c) {
    const SessionCamera& sc = session.cameras[c];
    const int n = static_cast<int>(per_camera[c].size());
    if (!sc.timestamps.empty()) {
      std::vector<double>& t = (*times)[c];
      if (static_cast<int>(t.size()) != n) {
        throw Error::BadInput(sc.timestamps, std::to_string(t.size()) + " timestamps for the " +
                                                 std::to_string(n) + " trial frames of camera '" +
                                                 sc.name + "'");
      }
      for (double& v : t) v += sc.time_offset_s;
      // Seconds on the reference clock (reference frame f at f / fps): times far beyond the
      // footage's length are another clock or unit (epoch seconds, milliseconds).
      const double last_frame = n > 0 ? t.back() * session.fps : 0.0;
      if (n > 0 && !(last_frame >= 0.0 && last_frame <= 4.0 * longest + 10.0 * session.fps)) {
        throw Error::BadInput(
            sc.timestamps,
            "timestamps must be seconds on the reference clock (reference frame f at f / " +
                FormatNumber(session.fps) + " Hz): the last, " + FormatNumber(t.back()) +
                " s, is " + (last_frame < 0.0 ? "before its zero" : "far beyond the footage"));
      }
      if (n > 0) frames = std::max(frames, static_cast<int>(std::floor(last_frame + 1e-9)) + 1);
      continue;
    }
    if (sc.time_offset_s != 0.0 || sc.rate_ratio != 1.0) {
      // Frame k at (k / rate_ratio − frame_offset) / fps + time_offset_s.
      (*times)[c].resize(n);
      for (int k = 0; k < n; ++k) {
        (*times)[c][k] = (k / sc.rate_ratio - sc.frame_offset) / session.fps + sc.time_offset_s;
      }
      if (n > 0) {
        frames = std::max(
            frames, static_cast<int>(std::floor((*times)[c].back() * session.fps + 1e-9)) + 1);
      }
    } else {
      frames = std::max(frames, n - sc.frame_offset);
    }
  }
  return frames;
}

// The detections on `frames` reference frames, by rig camera: resampled at f / fps from the
// exposure times `times` (s) where given or the camera has a rolling shutter (then each row at
// its own time), else by frame offset (reference frame f ↔ camera
// frame f + frame_offset); adds the detections lost in resampling to `retime_dropped`.
FrameDetections AlignDetections(const Session& session, const Rig& rig,
                                const std::vector<int>& rig_index, PerCameraDetections& per_camera,
                                const std::vector<std::vector<double>>& times, int frames,
                                long* retime_dropped) {
  const int nc = static_cast<int>(per_camera.size());
  FrameDetections aligned(std::max(0, frames),
                          std::vector<std::vector<vision::TagDetection>>(rig.size()));
  for (int c = 0; c < nc; ++c) {
    const SessionCamera& sc = session.cameras[c];
    const Camera& cam = rig.camera(rig_index[c]);
    // A rolling shutter: resampled from its frame times (and each row's offset) as well.
    std::vector<double> frame_times = times[c];
    if (frame_times.empty() && cam.line_delay_s() > 0.0) {
      frame_times.resize(per_camera[c].size());
      for (std::size_t k = 0; k < frame_times.size(); ++k) {
        frame_times[k] = (static_cast<double>(k) - sc.frame_offset) / session.fps;
      }
    }
    if (!frame_times.empty()) {
      // Neighbours up to 2.5 of the camera's median frame interval apart (one dropped frame).
      long lost = 0;
      auto resampled = ResampleDetections(per_camera[c], frame_times, session.fps, frames, 0.0,
                                          &lost, cam.line_delay_s(), cam.height());
      *retime_dropped += lost;
      for (int f = 0; f < frames; ++f) aligned[f][rig_index[c]] = std::move(resampled[f]);
      continue;
    }
    for (int f = 0; f < frames; ++f) {
      const int k = f + sc.frame_offset;
      if (k >= 0 && k < static_cast<int>(per_camera[c].size())) {
        aligned[f][rig_index[c]] = std::move(per_camera[c][k]);
      }
    }
  }
  return aligned;
}

}  // namespace

SessionDetections DetectSessionTags(const Session& session, const Rig& rig,
                                    const ReconstructOptions& options, bool check_offsets) {
  const MarkerMap map = MarkerMap::FromSession(session);
  if (map.tags.empty()) throw Error::BadInput(session.path, "the session has no marker map");
  const std::vector<int> rig_index = RigIndices(session, rig);
  // Timestamp files are read before the detection so that a bad file fails at once.
  SessionDetections out;
  if (check_offsets) ReadSessionTimestamps(session);
  const auto t0 = std::chrono::steady_clock::now();
  long total = 0;
  std::vector<vision::FrameReader> readers = OpenTrialFootage(session, rig, rig_index, &total);
  // A frame_offset beyond the container's count fails before the decoding; the exact checks
  // follow it (CheckSessionFootage).
  for (int c = 0; c < static_cast<int>(readers.size()) && check_offsets; ++c) {
    if (session.cameras[c].timestamps.empty()) {
      CheckFrameOffsetBound(session, c, readers[c].frame_count());
    }
  }
  out.per_camera =
      DetectTrialFootage(session, rig, rig_index, map, options, readers, total, &out.checks);
  out.seconds_detect = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

ReconstructionResult ReconstructDetections(const Session& session, const Rig& rig,
                                           SessionDetections detections,
                                           const ReconstructOptions& options) {
  const MarkerMap map = MarkerMap::FromSession(session);
  if (map.tags.empty()) throw Error::BadInput(session.path, "the session has no marker map");
  const std::vector<int> rig_index = RigIndices(session, rig);
  if (detections.per_camera.size() != session.cameras.size()) {
    throw Error::Usage("reconstruct: detections of " +
                       std::to_string(detections.per_camera.size()) + " cameras for a session of " +
                       std::to_string(session.cameras.size()));
  }
  std::vector<std::vector<double>> times = ReadSessionTimestamps(session);
  // Onto the reference frames: by frame offset (reference frame f ↔ camera frame
  // f + frame_offset), or resampled at f / fps from the frames' exposure times (the camera's
  // timestamps, or its frame times shifted by a sub-frame time offset or another rate).
  std::vector<vision::FootageCheck> checks = std::move(detections.checks);
  const int frames = ReferenceFrames(session, detections.per_camera, &times);
  CheckSessionFootage(session, times, &checks);
  long retime_dropped = 0;
  const FrameDetections aligned = AlignDetections(session, rig, rig_index, detections.per_camera,
                                                  times, frames, &retime_dropped);
  ReconstructionResult r =
      TriangulateDetections(rig, map, aligned, session.fps, options.triangulation);
  r.summary.seconds_detect = detections.seconds_detect;
  r.summary.retime_dropped_detections = retime_dropped;
  for (vision::FootageCheck& c : checks) {
    r.summary.warnings.insert(r.summary.warnings.end(), c.warnings.begin(), c.warnings.end());
  }
  r.summary.footage = std::move(checks);
  return r;
}

ReconstructionResult ReconstructSession(const Session& session, const Rig& rig,
                                        const ReconstructOptions& options) {
  return ReconstructDetections(session, rig, DetectSessionTags(session, rig, options, true),
                               options);
}

void WriteObservationTable(const std::string& path, const ReconstructionResult& result,
                           const Rig& rig) {
  const auto& names = result.landmarks.marker_names();
  const double fps = result.landmarks.time_base().rate_hz();
  WriteFileAtomically(path, [&](std::ostream& os) {
    os.precision(10);
    os << "frame,time_s,landmark,camera,u,v,residual_u,residual_v,used\n";
    for (const ObservationRecord& r : result.observations) {
      os << r.frame << ',' << r.frame / fps << ',' << names[r.landmark] << ','
         << rig.camera(r.camera).name() << ',' << r.pixel.x() << ',' << r.pixel.y() << ',';
      if (std::isfinite(r.residual.x())) {
        os << r.residual.x() << ',' << r.residual.y();
      } else {
        os << ',';
      }
      os << ',' << (r.used ? 1 : 0) << '\n';
    }
  });
}

std::vector<ObservationRecord> ReadObservationTable(const std::string& path,
                                                    const std::vector<std::string>& landmark_names,
                                                    const Rig& rig) {
  return ParseObservationTable(ReadFileToString(path), path, landmark_names, rig);
}

std::vector<ObservationRecord> ParseObservationTable(std::string_view text, const std::string& path,
                                                     const std::vector<std::string>& landmark_names,
                                                     const Rig& rig) {
  std::unordered_map<std::string, int> landmark;
  for (std::size_t i = 0; i < landmark_names.size(); ++i)
    landmark[landmark_names[i]] = static_cast<int>(i);
  std::istringstream in{std::string(text)};
  std::string line;
  long line_no = 1;
  if (!std::getline(in, line) || line.rfind("frame,time_s,landmark,camera,u,v", 0) != 0) {
    throw Error::BadInputAtLine(path, 1, "not a kinetrace observation table (header)");
  }
  std::vector<ObservationRecord> out;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) f.push_back(cell);
    if (line.back() == ',') f.push_back("");
    if (f.size() != 9) throw Error::BadInputAtLine(path, line_no, "expected 9 columns");
    ObservationRecord r;
    try {
      std::size_t used = 0;
      r.frame = std::stoi(f[0], &used);
      if (used != f[0].size() || r.frame < 0) throw std::invalid_argument("frame");
      r.pixel = {std::stod(f[4]), std::stod(f[5])};
      if (!f[6].empty()) r.residual = {std::stod(f[6]), std::stod(f[7])};
      r.used = f[8] == "1";
    } catch (const std::exception&) {
      throw Error::BadInputAtLine(path, line_no, "malformed number");
    }
    const auto l = landmark.find(f[2]);
    if (l == landmark.end())
      throw Error::BadInputAtLine(path, line_no, "unknown landmark '" + f[2] + "'");
    r.landmark = l->second;
    const auto c = rig.IndexOf(f[3]);
    if (!c) throw Error::BadInputAtLine(path, line_no, "unknown camera '" + f[3] + "'");
    r.camera = static_cast<int>(*c);
    out.push_back(r);
  }
  return out;
}

}  // namespace kt::reconstruct
