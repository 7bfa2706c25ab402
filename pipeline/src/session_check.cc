#include "kinetrace/pipeline/session_check.h"

#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/vision/apriltag_family.h"

namespace kt::pipeline {
namespace {

// "pelvis, femur_r, …" (the first `limit` segment names).
std::string SegmentList(const skeleton::Model& model, std::size_t limit = 12) {
  std::string list;
  for (std::size_t i = 0; i < model.segments.size() && i < limit; ++i) {
    list += (i ? ", " : "") + model.segments[i].name;
  }
  if (model.segments.size() > limit) list += ", …";
  return list.empty() ? "none" : list;
}

}  // namespace

void CheckMarkerMap(const Session& session) {
  const vision::AprilTagFamily* family = vision::FindAprilTagFamily(session.tag_family);
  if (family == nullptr) {
    std::string known;
    for (const std::string& n : vision::AprilTagFamilyNames())
      known += (known.empty() ? "" : ", ") + n;
    throw Error::BadInput(session.path, "[markers] family '" + session.tag_family +
                                            "' is not an AprilTag family (" + known + ")");
  }
  for (const SessionTag& t : session.tags) {
    if (t.id < 0 || t.id >= family->codes) {
      throw Error::BadInput(session.path, "[markers] tag id " + std::to_string(t.id) +
                                              " does not exist in " + family->name + " (ids 0–" +
                                              std::to_string(family->codes - 1) + ")");
    }
  }
}

void CheckModelCoversTags(const Session& session, const skeleton::Model& model) {
  for (const SessionTag& t : session.tags) {
    if (model.FindSegment(t.segment) < 0) {
      throw Error::BadInput(session.path, "[markers] tag " + std::to_string(t.id) +
                                              ": the body model has no segment '" + t.segment +
                                              "' (its segments: " + SegmentList(model) + ")");
    }
    bool covered = false;
    for (const std::string& name : skeleton::TagLandmarkNames(t.segment, t.id)) {
      covered = covered || model.FindMarker(name) >= 0;
    }
    if (!covered) {
      throw Error::BadInput(session.path, "[markers] tag " + std::to_string(t.id) + " on '" +
                                              t.segment +
                                              "': the body model has no marker for it (" +
                                              skeleton::TagLandmarkNames(t.segment, t.id).front() +
                                              ", …), so the fit would ignore it");
    }
  }
}

}  // namespace kt::pipeline
