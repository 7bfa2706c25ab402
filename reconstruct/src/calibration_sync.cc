#include "kinetrace/reconstruct/calibration_sync.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/calibrate_footage.h"
#include "kinetrace/calib/intrinsics.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"

namespace kt::reconstruct {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Below this rate (Hz) calibration frames are stills, too far apart to time.
constexpr double kMinSyncFps = 15.0;

// The common frame rate of the footage (Hz); throws bad input naming the session otherwise.
double CommonFps(const Session& session, const calib::FootageBoardViews& views) {
  const double fps = views.fps.empty() ? 0.0 : views.fps[0];
  for (std::size_t c = 0; c < views.fps.size(); ++c) {
    const std::string& name = session.cameras[c].name;
    if (!(views.fps[c] >= kMinSyncFps)) {
      throw Error::BadInput(session.path,
                            "camera " + name + ": its calibration footage runs at " +
                                FormatNumber(views.fps[c]) +
                                " fps; synchronising it needs video at ≥ 15 fps (stills are too "
                                "far apart to time)");
    }
    if (std::abs(views.fps[c] - fps) > 1e-6 * fps) {
      throw Error::BadInput(session.path, "camera " + name + ": its calibration footage runs at " +
                                              FormatNumber(views.fps[c]) + " fps, camera " +
                                              session.cameras[0].name + "'s at " +
                                              FormatNumber(fps) +
                                              " fps; synchronising needs one frame rate");
    }
  }
  return fps;
}

// The session's calibration file, when it can be read.
std::optional<Rig> LabCalibration(const Session& session) {
  if (session.calibration_file.empty() || !std::filesystem::exists(session.calibration_file)) {
    return std::nullopt;
  }
  try {
    return ReadCalibrationToml(session.calibration_file);
  } catch (const Error&) {
    return std::nullopt;
  }
}

// Step 2: camera c's intrinsics (identity pose), or std::nullopt with `why`.
std::optional<Camera> Intrinsics(const calib::Board& board, const Session& session,
                                 const std::optional<Rig>& lab,
                                 const calib::FootageBoardViews& views, int c, std::string* why) {
  const std::string& name = session.cameras[c].name;
  const int w = views.width[c], h = views.height[c];
  if (lab) {
    if (const auto k = lab->IndexOf(name)) {
      Camera cam = lab->camera(*k);
      if (cam.width() == w && cam.height() == h) {
        cam.set_pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
        return cam;
      }
    }
  }
  calib::IntrinsicsOptions io;
  io.camera_name = name;
  io.camera = c;
  io.threads = 1;
  try {
    calib::IntrinsicsResult r = calib::CalibrateIntrinsics(board, w, h, views.views[c], io);
    Camera cam = r.camera;
    cam.set_name(name);
    return cam;
  } catch (const Error& e) {
    *why = "its intrinsics could not be calibrated from its views: " + e.message();
    return std::nullopt;
  }
}

SyncStatus StatusOf(calib::BoardOffsetStatus s) {
  switch (s) {
    case calib::BoardOffsetStatus::kReference:
      return SyncStatus::kReference;
    case calib::BoardOffsetStatus::kFound:
      return SyncStatus::kSynced;
    case calib::BoardOffsetStatus::kAmbiguous:
      return SyncStatus::kAmbiguous;
    case calib::BoardOffsetStatus::kNoOverlap:
      return SyncStatus::kNoOverlap;
    case calib::BoardOffsetStatus::kInsufficient:
      return SyncStatus::kInsufficient;
  }
  return SyncStatus::kInsufficient;
}

}  // namespace

CalibrationSyncResult SyncCalibrationFootage(const Session& session,
                                             const CalibrationSyncOptions& options) {
  if (!(options.max_offset_s > 0.0)) throw Error::Usage("sync: max_offset_s must be positive");
  const std::vector<calib::CameraFootage> footage = calib::SessionCalibrationFootage(session);
  const calib::Board board = calib::ReadBoardToml(session.board_file);
  const int n = static_cast<int>(footage.size());
  CalibrationSyncResult r;

  // 1. Detection in every frame_step-th frame.
  calib::CalibrateFootageOptions fo;
  fo.threads = options.threads;
  fo.frame_step = options.frame_step;
  fo.progress = options.progress;
  const calib::FootageBoardViews views = calib::DetectFootageBoards(board, footage, fo);
  r.detection_seconds = views.seconds;
  const auto t0 = Clock::now();
  r.fps = CommonFps(session, views);

  // 2. Intrinsics.
  const std::optional<Rig> lab = LabCalibration(session);
  std::vector<Camera> cams(n);
  std::vector<std::string> no_intrinsics(n);
  for (int c = 0; c < n; ++c) {
    const std::optional<Camera> cam = Intrinsics(board, session, lab, views, c, &no_intrinsics[c]);
    if (cam) {
      cams[c] = *cam;
    } else {
      cams[c].set_name(session.cameras[c].name);
      cams[c].set_image_size(views.width[c], views.height[c]);
    }
  }
  r.intrinsics = Rig(cams);

  // 3. Integer offsets from the board poses (cameras without intrinsics see no board).
  calib::BoardOffsetOptions bo;
  bo.fps = r.fps;
  bo.max_offset_s = options.max_offset_s;
  std::vector<std::vector<calib::ViewObservation>> usable = views.views;
  for (int c = 0; c < n; ++c) {
    if (!no_intrinsics[c].empty()) usable[c].clear();
  }
  r.offsets = calib::EstimateBoardOffsets(board, cams, usable, bo);
  r.sync.cameras.resize(n);
  for (int c = 0; c < n; ++c) {
    const calib::BoardOffset& b = r.offsets[c];
    CameraSync& cs = r.sync.cameras[c];
    cs.name = session.cameras[c].name;
    cs.status = StatusOf(b.status);
    cs.message = no_intrinsics[c].empty() ? b.message : no_intrinsics[c];
    cs.synced_against = b.placed_against;
    cs.frame_offset = b.frame_offset;
    cs.time_offset_s = b.time_offset_s;
    cs.rate_ratio = b.rate_ratio;
    cs.rate_fitted = b.rate_fitted;
    cs.time_offset_se_s = b.time_offset_se_s;
    cs.rate_se_ppm = b.rate_se_ppm;
    cs.windows = b.windows;
    cs.points = b.pairs;
    cs.residual_px = b.agreement_px;
    cs.rivals = b.rivals;
    cs.candidate_offsets = b.candidate_offsets;
    cs.agreement_px = b.curve_px;
  }
  r.seconds = r.sync.seconds = SecondsSince(t0);
  return r;
}

Session SessionWithCalibrationSync(const Session& session, const CalibrationSyncResult& result) {
  std::string failed;
  Session out = session;
  for (std::size_t c = 0; c < session.cameras.size(); ++c) {
    const CameraSync& cs = result.sync.cameras.at(c);
    SessionCamera& sc = out.cameras[c];
    if (cs.status == SyncStatus::kReference) {
      sc.calibration_frame_offset = 0;
      sc.calibration_time_offset_s = 0.0;
    } else if (cs.status == SyncStatus::kSynced) {
      sc.calibration_frame_offset = cs.frame_offset;
      sc.calibration_time_offset_s = cs.time_offset_s;
      if (cs.rate_fitted && sc.timestamps.empty()) sc.rate_ratio = cs.rate_ratio;
    } else {
      failed +=
          "\n  camera '" + sc.name + "': " + std::string(ToString(cs.status)) + ": " + cs.message;
    }
  }
  if (!failed.empty()) {
    throw Error::BadInput(session.path,
                          "the calibration footage could not all be synchronised:" + failed);
  }
  return out;
}

}  // namespace kt::reconstruct
