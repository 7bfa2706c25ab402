#include "kinetrace/reconstruct/sync_session.h"

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/json.h"
#include "sync_internal.h"

namespace kt::reconstruct {
namespace {

// The rig index of every session camera (kt::Error naming the session for one not in the rig).
std::vector<int> RigIndexOf(const Session& session, const Rig& rig) {
  std::vector<int> out;
  for (const SessionCamera& sc : session.cameras) {
    const auto k = rig.IndexOf(sc.name);
    if (!k) {
      throw Error::BadInput(session.path, "camera '" + sc.name + "' is not in the calibration");
    }
    out.push_back(static_cast<int>(*k));
  }
  return out;
}

nlohmann::json NumberOrNull(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

}  // namespace

SyncResult SyncSessionDetections(const Session& session, const Rig& rig,
                                 const SessionDetections& detections, SyncOptions options) {
  const std::vector<int> rig_index = RigIndexOf(session, rig);
  if (detections.per_camera.size() != session.cameras.size()) {
    throw Error::Usage("sync: detections of " + std::to_string(detections.per_camera.size()) +
                       " cameras for a session of " + std::to_string(session.cameras.size()));
  }
  for (const SessionCamera& sc : session.cameras) {
    if (!sc.timestamps.empty()) {
      throw Error::BadInput(session.path,
                            "camera '" + sc.name +
                                "' has timestamps: the sync estimates frame_offset, time_offset_ms "
                                "and rate_ratio, which its timestamps replace (remove them to "
                                "synchronise it from the footage)");
    }
  }
  const MarkerMap map = MarkerMap::FromSession(session);
  std::vector<SyncFrames> tracks(rig.size());
  for (std::size_t c = 0; c < session.cameras.size(); ++c) {
    tracks[rig_index[c]] =
        SyncPointsOfTags(detections.per_camera[c], map, rig.camera(rig_index[c]));
  }
  options.fps = session.fps;
  options.tag_size_m = session.tag_size_m;
  options.reference = rig_index.empty() ? 0 : rig_index[0];
  return EstimateSync(tracks, rig, options);
}

Session SessionWithSync(const Session& session, const Rig& rig, const SyncResult& result) {
  const std::vector<int> rig_index = RigIndexOf(session, rig);
  std::string failed;
  Session out = session;
  for (std::size_t c = 0; c < session.cameras.size(); ++c) {
    const CameraSync& cs = result.cameras.at(rig_index[c]);
    SessionCamera& sc = out.cameras[c];
    if (cs.status == SyncStatus::kReference) {
      sc.frame_offset = 0;
      sc.time_offset_s = 0.0;
      sc.rate_ratio = 1.0;
    } else if (cs.status == SyncStatus::kSynced) {
      sc.frame_offset = cs.frame_offset;
      sc.time_offset_s = cs.time_offset_s;
      sc.rate_ratio = cs.rate_ratio;
    } else {
      failed +=
          "\n  camera '" + sc.name + "': " + std::string(ToString(cs.status)) + ": " + cs.message;
    }
  }
  if (!failed.empty()) {
    throw Error::BadInput(session.path,
                          "the cameras could not all be synchronised from the footage:" + failed);
  }
  return out;
}

std::vector<std::string> CheckSessionTiming(const Session& session, const Rig& rig,
                                            const SessionDetections& detections) {
  std::vector<std::string> out;
  if (session.cameras.size() < 2) return out;
  for (const SessionCamera& sc : session.cameras) {
    if (!sc.timestamps.empty() || sc.rate_ratio != 1.0) return out;
  }
  SyncOptions o;
  o.integer_only = true;
  o.max_offset_s = 2.0;
  o.search_frames = 150;
  const SyncResult r = SyncSessionDetections(session, rig, detections, o);
  const std::vector<int> rig_index = RigIndexOf(session, rig);
  const SessionCamera& ref = session.cameras[0];
  for (std::size_t c = 1; c < session.cameras.size(); ++c) {
    const CameraSync& cs = r.cameras.at(rig_index[c]);
    if (cs.status != SyncStatus::kSynced) continue;
    const SessionCamera& sc = session.cameras[c];
    // The session's frame offset of this camera against the reference camera's frames.
    const double claimed =
        (sc.frame_offset - ref.frame_offset) - (sc.time_offset_s - ref.time_offset_s) * session.fps;
    if (std::abs(cs.frame_offset - claimed) < 2.0) continue;
    out.push_back(
        "camera '" + sc.name + "': its tags agree with the other cameras' best at frame_offset " +
        std::to_string(cs.frame_offset) + " against camera '" + ref.name + "', the session gives " +
        internal::MessageNumber(claimed) +
        ": the cameras look unsynchronised — run kinetrace sync, or set [sync] auto = true");
  }
  return out;
}

std::string SyncSummary(const SyncResult& result) {
  std::string s;
  for (const CameraSync& cs : result.cameras) {
    s += cs.name + ": " + std::string(ToString(cs.status)) + " — " + cs.message + "\n";
  }
  return s;
}

void WriteSyncReport(const std::string& path, const SyncResult& result, const Rig& rig,
                     double fps) {
  nlohmann::json j;
  j["fps"] = fps;
  j["ok"] = result.ok();
  j["seconds"] = result.seconds;
  nlohmann::json cams = nlohmann::json::array();
  for (const CameraSync& cs : result.cameras) {
    nlohmann::json c;
    c["name"] = cs.name;
    c["status"] = std::string(ToString(cs.status));
    c["message"] = cs.message;
    c["synced_against"] = cs.synced_against >= 0
                              ? nlohmann::json(rig.camera(cs.synced_against).name())
                              : nlohmann::json(nullptr);
    c["frame_offset"] = cs.frame_offset;
    c["time_offset_ms"] = 1e3 * cs.time_offset_s;
    c["time_offset_se_ms"] = NumberOrNull(1e3 * cs.time_offset_se_s);
    c["rate_ratio"] = cs.rate_ratio;
    c["rate_fitted"] = cs.rate_fitted;
    c["rate_se_ppm"] = cs.rate_se_ppm;
    c["repeated_frames"] = cs.repeated_frames;
    c["rival_frame_offsets"] = cs.rivals;
    c["windows"] = cs.windows;
    c["points"] = cs.points;
    c["mean_distance_px"] = cs.residual_px;
    nlohmann::json px = nlohmann::json::array();
    for (const double v : cs.agreement_px) px.push_back(NumberOrNull(v));
    c["agreement"] = {{"frame_offsets", cs.candidate_offsets}, {"mean_distance_px", px}};
    cams.push_back(c);
  }
  j["cameras"] = cams;
  WriteFileAtomically(path, kt::json::ToText(j));
}

}  // namespace kt::reconstruct
