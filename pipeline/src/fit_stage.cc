// The fit stage: skeleton::SolveInverseKinematics with its artefacts.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/json.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/skeleton/model_io.h"
#include "stage_util.h"

namespace kt::pipeline {
namespace {

// "a, b, c, … (N in all)": the first few names of a list.
std::string SomeNames(const std::vector<std::string>& names) {
  constexpr std::size_t kShown = 5;
  std::string out;
  for (std::size_t i = 0; i < names.size() && i < kShown; ++i) {
    out += (i > 0 ? ", " : "") + names[i];
  }
  if (names.size() > kShown) out += ", …";
  return out + " (" + std::to_string(names.size()) + " in all)";
}

// Throws kt::Error (kBadInput, naming `source`) when no model marker has data in `markers`.
void RequireMatchingMarkers(const skeleton::Model& model, const MarkerTrajectories& markers,
                            const std::string& source) {
  const std::string where = source.empty() ? std::string("the marker data") : source;
  if (model.markers.empty()) {
    throw Error::BadInput(where, "fit: no model marker matches a marker label: the model '" +
                                     model.name + "' has no markers");
  }
  std::vector<std::string> model_names;
  for (const skeleton::Marker& m : model.markers) {
    if (markers.FindMarker(m.name)) return;
    model_names.push_back(m.name);
  }
  const std::vector<std::string>& data_names = markers.marker_names();
  throw Error::BadInput(where,
                        "fit: no model marker matches a marker label of the data; model "
                        "markers: " +
                            SomeNames(model_names) + "; data labels: " +
                            (data_names.empty() ? std::string("none") : SomeNames(data_names)));
}

// The mean marker RMS of a summary in mm with two decimals, or "-" when undefined.
std::string RmsText(double metres) {
  if (!std::isfinite(metres)) return "-";
  std::ostringstream os;
  os << std::fixed << std::setprecision(2) << 1000.0 * metres << " mm";
  return os.str();
}

}  // namespace

std::string FitFailure(const skeleton::IkSummary& s) {
  if (s.frames == 0 || 2 * s.frames_failed <= s.frames) return {};
  if (s.frames_failed == s.frames) return "every frame failed (" + std::to_string(s.frames) + ")";
  return std::to_string(s.frames_failed) + " of " + std::to_string(s.frames) +
         " frames failed (more than half)";
}

skeleton::Model SessionModel(const Session& s) {
  if (!s.model_file.empty()) return skeleton::ReadModelFile(s.model_file);
  if (s.model_builtin.empty()) {
    throw Error::BadInput(s.path, "no body model: give [model] builtin or file");
  }
  skeleton::BuiltinModelOptions o;
  o.height_m = s.model_height_m;
  if (s.tag_size_m > 0.0) o.tag_size_m = s.tag_size_m;
  int first = std::numeric_limits<int>::max();
  for (const SessionTag& t : s.tags) first = std::min(first, t.id);
  if (!s.tags.empty()) o.first_tag_id = first;
  return skeleton::BuiltinLowerBodyModel(o);
}

void WriteFitReport(const std::string& path, const skeleton::IkResult& r,
                    const FitStageOptions& options) {
  nlohmann::json j;
  j["model"] = options.model_source;
  j["markers"] = options.markers_source;
  j["frames"] = r.summary.frames;
  j["frames_failed"] = r.summary.frames_failed;
  const std::string failure = FitFailure(r.summary);
  j["verdict"] = {{"ok", failure.empty()},
                  {"reasons", failure.empty() ? std::vector<std::string>{}
                                              : std::vector<std::string>{failure}}};
  j["marker_rms_mean_m"] = kt::json::Number(r.summary.marker_rms_mean_m);
  j["marker_max_m"] = kt::json::Number(r.summary.marker_max_m);
  j["coordinates"] = r.coordinate_names;
  j["seconds"] = r.summary.seconds;
  j["threads"] = r.summary.threads;
  j["model_markers_without_data"] = r.summary.model_markers_without_data;
  j["data_markers_not_in_model"] = r.summary.data_markers_not_in_model;
  j["unobserved_coordinates"] = r.summary.unobserved_coordinates;
  j["ignored_model_elements"] = options.ignored_model_elements;
  nlohmann::json failed = nlohmann::json::array();
  for (const auto& f : r.frames) {
    if (f.valid) continue;
    failed.push_back({{"time_s", f.time_s},
                      {"status", skeleton::IkFrameStatusName(f.status)},
                      {"reason", f.reason}});
  }
  j["failed_frames"] = failed;
  WriteJsonFile(path, j);
}

FitStageResult FitStage(const Session& session, const ArtefactLayout& layout,
                        const FitStageOptions& options) {
  FitStageOptions o = options;
  if (!o.model) {
    o.model = SessionModel(session);
    if (o.model_source.empty()) {
      o.model_source =
          !session.model_file.empty() ? session.model_file : "builtin:" + session.model_builtin;
    }
  }
  MarkerTrajectories read;
  const MarkerTrajectories* markers = o.markers;
  if (markers == nullptr) {
    read = ReadMarkerFile(layout.Path(Artefact::kLandmarksSmoothed)).data;
    markers = &read;
    if (o.markers_source.empty()) o.markers_source = layout.Path(Artefact::kLandmarksSmoothed);
  }
  RequireMatchingMarkers(*o.model, *markers, o.markers_source);
  FitStageResult out;
  out.ik = skeleton::SolveInverseKinematics(*o.model, *markers, o.tasks, o.ik);
  const skeleton::IkResult& r = out.ik;
  if (r.summary.frames == 0) {
    throw Error::Usage("fit: no frame of '" + o.markers_source + "' lies in the time range");
  }
  if (layout.Wanted(Artefact::kCoordinates)) {
    skeleton::WriteIkCoordinates(layout.Path(Artefact::kCoordinates), *o.model, r);
  }
  if (layout.Wanted(Artefact::kMarkerErrors)) {
    skeleton::WriteIkMarkerErrors(layout.Path(Artefact::kMarkerErrors), r);
  }
  if (layout.Wanted(Artefact::kFitReport)) WriteFitReport(layout.Path(Artefact::kFitReport), r, o);
  out.failure = FitFailure(r.summary);
  out.ok = out.failure.empty();
  std::ostringstream os;
  os << r.summary.frames << " frames (" << r.summary.frames_failed << " failed), marker RMS "
     << RmsText(r.summary.marker_rms_mean_m);
  if (!r.summary.unobserved_coordinates.empty()) {
    const std::size_t n = r.summary.unobserved_coordinates.size();
    os << ", " << n << (n == 1 ? " coordinate" : " coordinates") << " no marker moves (NaN)";
  }
  if (!out.ok) os << "; the fit failed: " << out.failure;
  out.summary = os.str();
  return out;
}

}  // namespace kt::pipeline
