// --fix: the safe corrections of a diagnosis (re-time a late camera, drop a faulty one) and
// re-triangulation of the corrected observations.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <tuple>

#include "diagnose_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "retime_internal.h"

namespace kt::reconstruct {

namespace {

// The camera with the joint estimate's correction applied: rotated about its centre, the
// principal point shifted; or (rotation_only) the offset o folded into the rotation as the
// pan/tilt that moves the image centre by o (u shift fx·ω_y, v shift −fy·ω_x).
Camera Reoriented(const Camera& camera, const CameraDiagnosis& cd, bool rotation_only) {
  Eigen::Vector3d omega = cd.rotation_deg * std::numbers::pi / 180.0;
  Eigen::Vector2d offset = cd.offset_px;
  if (rotation_only) {
    omega.x() -= offset.y() / camera.fy();
    omega.y() += offset.x() / camera.fx();
    offset.setZero();
  }
  Eigen::Matrix<double, 6, 1> correction;
  correction << omega, offset, 0.0;
  return internal::CorrectedCamera(camera, correction);
}

}  // namespace

ReconstructionResult TriangulateObservations(const Rig& rig,
                                             const std::vector<ObservationRecord>& observations,
                                             int num_frames, const std::vector<std::string>& names,
                                             double fps, const TriangulationOptions& options) {
  if (!(fps > 0.0)) throw Error::Usage("triangulate: fps must be positive");
  const int nl = static_cast<int>(names.size());
  const int nc = static_cast<int>(rig.size());
  std::vector<ObservationRecord> sorted;
  sorted.reserve(observations.size());
  for (const ObservationRecord& r : observations) {
    if (r.frame < 0 || r.frame >= num_frames || r.landmark < 0 || r.landmark >= nl ||
        r.camera < 0 || r.camera >= nc) {
      throw Error::Usage("triangulate: observation outside the frames, landmarks or cameras");
    }
    sorted.push_back(r);
  }
  std::stable_sort(
      sorted.begin(), sorted.end(), [](const ObservationRecord& a, const ObservationRecord& b) {
        return std::tie(a.frame, a.landmark, a.camera) < std::tie(b.frame, b.landmark, b.camera);
      });
  ReconstructionResult out;
  out.landmarks = MarkerTrajectories(num_frames, names, TimeBase::Constant(fps));
  out.landmarks.set_source_unit(LengthUnit::kMetre);
  out.angle_deg.assign(static_cast<std::size_t>(num_frames) * nl,
                       std::numeric_limits<double>::quiet_NaN());
  out.summary.frames = num_frames;
  out.summary.landmarks = nl;
  out.summary.detections_per_camera.assign(nc, 0);
  const Triangulator tri(rig, options);
  std::vector<Observation2D> obs;
  std::vector<double> rms;
  long valid = 0;
  for (std::size_t i = 0; i < sorted.size();) {
    std::size_t j = i;
    while (j < sorted.size() && sorted[j].frame == sorted[i].frame &&
           sorted[j].landmark == sorted[i].landmark)
      ++j;
    obs.clear();
    for (std::size_t k = i; k < j; ++k) obs.push_back({sorted[k].camera, sorted[k].pixel});
    const TriangulatedPoint p = tri.Triangulate(obs);
    for (std::size_t k = i; k < j; ++k) {
      ObservationRecord r = sorted[k];
      r.residual = Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
      r.used = false;
      if (p.valid) {
        const auto used = std::find(p.cameras.begin(), p.cameras.end(), r.camera);
        r.used = used != p.cameras.end();
        if (r.used) {
          r.residual = p.residuals[used - p.cameras.begin()];
        } else if (const auto px = rig.camera(r.camera).Project(p.position)) {
          r.residual = r.pixel - *px;
          ++out.summary.dropped_observations;
        }
      }
      out.observations.push_back(r);
    }
    if (p.valid) {
      const int f = sorted[i].frame, l = sorted[i].landmark;
      out.landmarks.SetSample(f, l, p.position, p.ray_distance_m, p.camera_mask);
      out.angle_deg[static_cast<std::size_t>(f) * nl + l] = p.angle_deg;
      rms.push_back(p.rms_px);
      ++valid;
    }
    i = j;
  }
  out.summary.valid_fraction =
      num_frames * nl > 0 ? static_cast<double>(valid) / (double(num_frames) * nl) : 0.0;
  if (!rms.empty()) {
    std::nth_element(rms.begin(), rms.begin() + rms.size() / 2, rms.end());
    out.summary.median_rms_px = rms[rms.size() / 2];
  }
  return out;
}

namespace {

// Re-orients (in out->rig) the cameras with a systematic pose or bias verdict and a finite
// joint estimate, marking them in `reoriented` (size nc) and saying so in out->actions.
void ReorientCameras(const Rig& rig, const Diagnosis& diagnosis, const FixOptions& options,
                     std::vector<bool>* reoriented, FixResult* out) {
  const int nc = static_cast<int>(rig.size());
  if (options.reorient != FixOptions::Reorientation::kOff) {
    for (int c = 0; c < nc; ++c) {
      const CameraDiagnosis& cd = diagnosis.cameras[c];
      if (!cd.systematic ||
          (cd.kind != ErrorKind::kCameraPose && cd.kind != ErrorKind::kCameraBias))
        continue;
      if (!cd.rotation_deg.allFinite() || !cd.offset_px.allFinite()) continue;
      out->rig.set_camera(c,
                          Reoriented(rig.camera(c), cd,
                                     options.reorient == FixOptions::Reorientation::kRotationOnly));
      (*reoriented)[c] = true;
      out->reoriented_cameras.push_back(c);
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "re-oriented %s (%s): rotated %.3f° about its centre, principal point "
                    "shifted (%+.2f, %+.2f) px",
                    rig.camera(c).name().c_str(), ToString(cd.kind), cd.rotation_deg.norm(),
                    cd.offset_px.x(), cd.offset_px.y());
      out->actions.push_back(buf);
    }
  }
}

// Marks in `drop` (size nc) the faulty cameras not re-oriented, the worst (largest image effect,
// px) first, keeping ≥ 2 cameras; says so in out->actions.
void DropFaultyCameras(const Rig& rig, const Diagnosis& diagnosis,
                       const std::vector<bool>& reoriented, std::vector<bool>* drop,
                       FixResult* out) {
  const int nc = static_cast<int>(rig.size());
  std::vector<int> faulty;
  for (int c = 0; c < nc; ++c) {
    const CameraDiagnosis& cd = diagnosis.cameras[c];
    if (cd.systematic && !reoriented[c] &&
        (cd.kind == ErrorKind::kCameraPose || cd.kind == ErrorKind::kCameraBias ||
         cd.kind == ErrorKind::kDistortion))
      faulty.push_back(c);
  }
  auto effect = [&](int c) {
    const CameraDiagnosis& cd = diagnosis.cameras[c];
    return cd.kind == ErrorKind::kCameraPose ? cd.pose_effect_px : cd.magnitude;
  };
  std::stable_sort(faulty.begin(), faulty.end(),
                   [&](int a, int b) { return effect(a) > effect(b); });
  int remaining = nc;
  for (int c : faulty) {
    if (remaining <= 2) {
      out->actions.push_back("kept " + rig.camera(c).name() + " (" +
                             ToString(diagnosis.cameras[c].kind) +
                             "): dropping it would leave fewer than 2 cameras");
      continue;
    }
    (*drop)[c] = true;
    --remaining;
    out->dropped_cameras.push_back(c);
    out->actions.push_back("dropped " + rig.camera(c).name() + " (" +
                           ToString(diagnosis.cameras[c].kind) + ")");
  }
}

// Sets out->time_shift_s (s) of each kept camera with a systematic time offset to minus the
// offset, saying so in out->actions.
void RetimeLateCameras(const Rig& rig, const Diagnosis& diagnosis, const std::vector<bool>& drop,
                       FixResult* out) {
  const int nc = static_cast<int>(rig.size());
  for (int c = 0; c < nc; ++c) {
    const CameraDiagnosis& cd = diagnosis.cameras[c];
    if (drop[c] || !cd.systematic || cd.kind != ErrorKind::kTimeOffset) continue;
    out->time_shift_s[c] = -1e-3 * cd.time_offset_ms;
    char buf[160];
    std::snprintf(buf, sizeof buf, "re-timed %s by %.2f ms (interpolated along its pixel tracks)",
                  rig.camera(c).name().c_str(), -cd.time_offset_ms);
    out->actions.push_back(buf);
  }
}

// Adds to `actions` the findings left unfixed: outliers (left to the subset selection), a noisy
// camera and scale.
void NoteUnfixed(const Diagnosis& diagnosis, std::vector<std::string>* actions) {
  for (const CameraDiagnosis& cd : diagnosis.cameras) {
    if (cd.systematic && cd.kind == ErrorKind::kOutliers)
      actions->push_back("left the outliers of " + cd.name +
                         " to the robust camera-subset selection");
    if (cd.systematic && cd.kind == ErrorKind::kCameraNoise) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "%s's noise not fixed (σ %.2f px, %.1f× the other cameras'): check its "
                    "focus, exposure, compression and mount (no safe correction)",
                    cd.name.c_str(), cd.noise_sigma_px, cd.noise_ratio);
      actions->push_back(buf);
    }
  }
  if (std::find(diagnosis.kinds.begin(), diagnosis.kinds.end(), ErrorKind::kScale) !=
      diagnosis.kinds.end())
    actions->push_back("scale error not fixed: recalibrate (no safe correction)");
}

// The observations of the cameras not dropped, each camera's pixels re-timed by time_shift_s
// (s; fps in Hz) along its (landmark, camera) track; counts the re-timed ones and those lost
// without neighbours.
std::vector<ObservationRecord> ShiftObservations(const std::vector<ObservationRecord>& observations,
                                                 const std::vector<bool>& drop,
                                                 const std::vector<double>& time_shift_s,
                                                 double fps, long* retimed_out, long* lost_out) {
  const int nc = static_cast<int>(drop.size());
  // Tracks per (landmark, camera), by frame.
  std::vector<ObservationRecord> kept;
  std::vector<std::size_t> order(observations.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    const auto& x = observations[a];
    const auto& y = observations[b];
    return std::tie(x.landmark, x.camera, x.frame) < std::tie(y.landmark, y.camera, y.frame);
  });
  long retimed = 0, lost = 0;
  for (std::size_t s = 0; s < order.size();) {
    std::size_t e = s;
    const ObservationRecord& first = observations[order[s]];
    while (e < order.size() && observations[order[e]].landmark == first.landmark &&
           observations[order[e]].camera == first.camera)
      ++e;
    const int c = first.camera;
    if (c < 0 || c >= nc || drop[c]) {
      s = e;
      continue;
    }
    const double shift_frames = time_shift_s[c] * fps;
    if (shift_frames == 0.0) {
      for (std::size_t k = s; k < e; ++k) kept.push_back(observations[order[k]]);
      s = e;
      continue;
    }
    // Pixel at frame f of this track, if present.
    std::vector<const ObservationRecord*> at;
    const int f0 = observations[order[s]].frame;
    const int f1 = observations[order[e - 1]].frame;
    at.assign(f1 - f0 + 1, nullptr);
    for (std::size_t k = s; k < e; ++k)
      at[observations[order[k]].frame - f0] = &observations[order[k]];
    auto px = [&](int f) -> const Eigen::Vector2d* {
      if (f < f0 || f > f1 || !at[f - f0] || !at[f - f0]->pixel.allFinite()) return nullptr;
      return &at[f - f0]->pixel;
    };
    for (std::size_t k = s; k < e; ++k) {
      ObservationRecord r = observations[order[k]];
      // The camera exposed at t + δ: the instant of frame f is its own frame f − δ·fps, i.e.
      // f + shift_frames with shift = −δ.
      if (!internal::InterpolateTrack(px, r.frame + shift_frames, &r.pixel)) {
        ++lost;
        continue;
      }
      ++retimed;
      kept.push_back(r);
    }
    s = e;
  }
  *retimed_out = retimed;
  *lost_out = lost;
  return kept;
}

}  // namespace

FixResult ApplyFixes(const Rig& rig, const MarkerTrajectories& landmarks,
                     const std::vector<ObservationRecord>& observations, const Diagnosis& diagnosis,
                     const FixOptions& options) {
  const int nc = static_cast<int>(rig.size());
  const int nf = static_cast<int>(landmarks.num_frames());
  const double fps = landmarks.time_base().rate_hz();
  if (static_cast<int>(diagnosis.cameras.size()) != nc) {
    throw Error::Usage("fix: the diagnosis has " + std::to_string(diagnosis.cameras.size()) +
                       " cameras, the rig " + std::to_string(nc));
  }
  FixResult out;
  out.time_shift_s.assign(nc, 0.0);
  out.rig = rig;
  std::vector<bool> drop(nc, false);
  // Re-orient cameras with a pose or bias verdict by the joint estimate.
  std::vector<bool> reoriented(nc, false);
  ReorientCameras(rig, diagnosis, options, &reoriented, &out);
  // Drop faulty cameras, the worst (largest image effect) first, keeping ≥ 2.
  if (options.drop_faulty_cameras) DropFaultyCameras(rig, diagnosis, reoriented, &drop, &out);
  if (options.apply_time_offsets) RetimeLateCameras(rig, diagnosis, drop, &out);
  NoteUnfixed(diagnosis, &out.actions);

  long retimed = 0, lost = 0;
  const std::vector<ObservationRecord> kept =
      ShiftObservations(observations, drop, out.time_shift_s, fps, &retimed, &lost);
  if (retimed > 0 || lost > 0) {
    out.actions.push_back(std::to_string(retimed) + " observations re-timed, " +
                          std::to_string(lost) + " without neighbours dropped");
  }
  out.changed =
      !out.dropped_cameras.empty() || !out.reoriented_cameras.empty() || retimed > 0 || lost > 0;
  ReconstructionResult r = TriangulateObservations(out.rig, kept, nf, landmarks.marker_names(), fps,
                                                   options.triangulation);
  out.landmarks = std::move(r.landmarks);
  out.landmarks.set_time_base(landmarks.time_base());
  out.landmarks.set_source_unit(landmarks.source_unit());
  out.observations = std::move(r.observations);
  if (out.actions.empty()) out.actions.push_back("nothing to fix: re-triangulated as is");
  return out;
}

namespace {

// Ordering of diagnoses after a fix: fewer systematic cameras, fewer findings, fewer outliers.
std::tuple<int, std::size_t, double> FixScore(const Diagnosis& d) {
  int cams = 0;
  double outliers = 0.0;
  for (const CameraDiagnosis& cd : d.cameras) {
    cams += cd.systematic;
    outliers += cd.outlier_fraction;
  }
  return {cams, d.findings.size(), outliers};
}

}  // namespace

FixResult ApplyFixesVerified(const Rig& rig, const MarkerTrajectories& landmarks,
                             const std::vector<ObservationRecord>& observations,
                             const Diagnosis& diagnosis, double tag_size_m,
                             const DiagnoseOptions& diagnose, Diagnosis* after,
                             const FixOptions& options) {
  FixOptions o = options;
  o.reorient = FixOptions::Reorientation::kJointEstimate;
  // The cameras a fix dropped are not part of what is diagnosed after it.
  auto diagnose_fixed = [&](const FixResult& f) {
    DiagnoseOptions without = diagnose;
    without.dropped_cameras = f.dropped_cameras;
    return Diagnose(f.rig, f.landmarks, f.observations, tag_size_m, without);
  };
  FixResult fixed = ApplyFixes(rig, landmarks, observations, diagnosis, o);
  Diagnosis d = diagnose_fixed(fixed);
  if (!fixed.reoriented_cameras.empty()) {
    o.reorient = FixOptions::Reorientation::kRotationOnly;
    FixResult alt = ApplyFixes(rig, landmarks, observations, diagnosis, o);
    Diagnosis da = diagnose_fixed(alt);
    if (FixScore(da) < FixScore(d)) {
      for (std::string& a : alt.actions) {
        const auto k = a.find(": rotated");
        if (a.rfind("re-oriented ", 0) == 0 && k != std::string::npos)
          a.insert(k, ", rotation only");
      }
      fixed = std::move(alt);
      d = std::move(da);
    }
  }
  bool still = false;
  for (int c : fixed.reoriented_cameras) {
    const CameraDiagnosis& cd = d.cameras[c];
    still = still || (cd.systematic &&
                      (cd.kind == ErrorKind::kCameraPose || cd.kind == ErrorKind::kCameraBias));
  }
  if (still) {
    std::vector<std::string> tried;
    for (int c : fixed.reoriented_cameras) tried.push_back(rig.camera(c).name());
    o.reorient = FixOptions::Reorientation::kOff;
    fixed = ApplyFixes(rig, landmarks, observations, diagnosis, o);
    for (const std::string& n : tried) {
      fixed.actions.insert(fixed.actions.begin(),
                           "re-orienting " + n + " left it systematic: dropped instead");
    }
    d = diagnose_fixed(fixed);
  }
  if (after) *after = std::move(d);
  return fixed;
}

}  // namespace kt::reconstruct
