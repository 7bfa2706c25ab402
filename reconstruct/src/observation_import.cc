#include "kinetrace/reconstruct/observation_import.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <unordered_map>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"

namespace kt::reconstruct {

std::string_view ToString(PixelConvention convention) {
  switch (convention) {
    case PixelConvention::kOpenCv:
      return "opencv";
    case PixelConvention::kCorner:
      return "corner";
    case PixelConvention::kOneBased:
      return "one-based";
  }
  return "opencv";
}

std::optional<PixelConvention> PixelConventionFromString(std::string_view text) {
  for (PixelConvention c :
       {PixelConvention::kOpenCv, PixelConvention::kCorner, PixelConvention::kOneBased}) {
    if (text == ToString(c)) return c;
  }
  return std::nullopt;
}

double PixelOffsetToOpenCv(PixelConvention convention) {
  switch (convention) {
    case PixelConvention::kOpenCv:
      return 0.0;
    case PixelConvention::kCorner:
      return -0.5;
    case PixelConvention::kOneBased:
      return -1.0;
  }
  return 0.0;
}

std::string_view ToString(ObservationTableKind kind) {
  return kind == ObservationTableKind::kTagCorners ? "tag corners" : "landmarks";
}

namespace {

constexpr std::int64_t kMaxFrame = 100'000'000;
constexpr std::int64_t kMaxTagId = 1'000'000;

// The columns of the table's shape.
struct Columns {
  ObservationTableKind kind = ObservationTableKind::kTagCorners;
  std::size_t frame = 0, camera = 0, tag = 0, corner = 0, landmark = 0, u = 0, v = 0;
};

Columns FindColumns(const TextTable& t) {
  const bool tags = t.FindColumn("tag") && t.FindColumn("corner");
  const bool landmarks = t.FindColumn("landmark").has_value();
  if (tags == landmarks) {
    throw Error::BadInputAtLine(
        t.file, 1,
        std::string(tags ? "both tag/corner and landmark columns"
                         : "neither tag and corner columns nor a landmark column") +
            ": an observation table is frame,camera,tag,corner,u,v (tag corners) or "
            "frame,camera,landmark,u,v (named landmarks)");
  }
  Columns c;
  c.kind = tags ? ObservationTableKind::kTagCorners : ObservationTableKind::kLandmarks;
  c.frame = t.Column("frame");
  c.camera = t.Column("camera");
  c.u = t.Column("u");
  c.v = t.Column("v");
  if (tags) {
    c.tag = t.Column("tag");
    c.corner = t.Column("corner");
  } else {
    c.landmark = t.Column("landmark");
  }
  return c;
}

// Reads rows into observations, checking the cells. One object per table.
class Importer {
 public:
  Importer(const TextTable& table, const Rig& rig, PixelConvention pixels)
      : t_(table), rig_(rig), offset_(PixelOffsetToOpenCv(pixels)), c_(FindColumns(table)) {
    for (std::size_t i = 0; i < rig.size(); ++i)
      camera_[rig.camera(i).name()] = static_cast<int>(i);
    out_.kind = c_.kind;
  }

  ImportedObservations Run() {
    if (t_.num_rows() == 0) throw Error::BadInput(t_.file, "the observation table has no rows");
    for (std::size_t r = 0; r < t_.num_rows(); ++r) {
      if (c_.kind == ObservationTableKind::kTagCorners) {
        TagRow(r);
      } else {
        LandmarkRow(r);
      }
    }
    out_.rows = static_cast<long>(t_.num_rows());
    if (c_.kind == ObservationTableKind::kTagCorners) AssembleTags();
    if (!(max_coordinate_ > 1.5)) {
      throw Error::BadInput(t_.file,
                            "every u and v lies within [0, 1.5]: normalised image coordinates? "
                            "The table must hold pixels");
    }
    return std::move(out_);
  }

 private:
  [[noreturn]] void Fail(std::size_t r, const std::string& what) const {
    throw Error::BadInputAtLine(t_.file, t_.row_lines[r], what);
  }

  int CameraOf(std::size_t r) const {
    const std::string& name = t_.Text(r, c_.camera);
    const auto it = camera_.find(name);
    if (it != camera_.end()) return it->second;
    std::string known;
    for (std::size_t i = 0; i < rig_.size(); ++i) {
      known += (i ? ", " : "") + rig_.camera(i).name();
    }
    Fail(r, "camera '" + name + "' is not in the calibration (its cameras: " + known + ")");
  }

  // The row's pixel in OpenCV's convention; false when u or v is missing.
  bool Pixel(std::size_t r, int camera, Eigen::Vector2d* px) {
    const double u = t_.Sample(r, c_.u), v = t_.Sample(r, c_.v);
    if (std::isnan(u) || std::isnan(v)) return false;
    max_coordinate_ = std::max({max_coordinate_, std::abs(u), std::abs(v)});
    *px = Eigen::Vector2d(u, v) + Eigen::Vector2d::Constant(offset_);
    const Camera& cam = rig_.camera(camera);
    // A detector extrapolates the corners of a tag cut by the image border beyond it, so only a
    // pixel far outside (wrong units or camera) is an error.
    const double w = cam.width(), h = cam.height();
    if (px->x() < -0.5 * w || px->y() < -0.5 * h || px->x() > 1.5 * w || px->y() > 1.5 * h) {
      Fail(r, "pixel (" + FormatNumber(u) + ", " + FormatNumber(v) + ") lies far outside the " +
                  std::to_string(cam.width()) + " × " + std::to_string(cam.height()) +
                  " image of camera '" + cam.name() + "'");
    }
    return true;
  }

  int Frame(std::size_t r) {
    const int f = static_cast<int>(t_.Integer(r, c_.frame, 0, kMaxFrame));
    out_.frames = std::max(out_.frames, f + 1);
    return f;
  }

  void TagRow(std::size_t r) {
    const int frame = Frame(r);
    const int camera = CameraOf(r);
    const int tag = static_cast<int>(t_.Integer(r, c_.tag, 0, kMaxTagId));
    const int corner = static_cast<int>(t_.Integer(r, c_.corner, 0, 3));
    PendingTag& p = tags_[{frame, camera, tag}];
    if (p.line[corner] != 0) {
      Fail(r, "corner " + std::to_string(corner) + " of tag " + std::to_string(tag) + " in frame " +
                  std::to_string(frame) + ", camera '" + rig_.camera(camera).name() +
                  "' was given on line " + std::to_string(p.line[corner]) + " already");
    }
    p.line[corner] = t_.row_lines[r];
    if (!Pixel(r, camera, &p.corners[corner])) p.missing = true;
  }

  void LandmarkRow(std::size_t r) {
    const int frame = Frame(r);
    const int camera = CameraOf(r);
    const std::string& name = t_.Text(r, c_.landmark);
    if (name.empty()) Fail(r, "empty landmark name");
    const auto [it, added] =
        landmark_.try_emplace(name, static_cast<int>(out_.landmark_names.size()));
    if (added) out_.landmark_names.push_back(name);
    const auto seen = seen_.try_emplace({frame, camera, it->second}, t_.row_lines[r]);
    if (!seen.second) {
      Fail(r, "landmark '" + name + "' in frame " + std::to_string(frame) + ", camera '" +
                  rig_.camera(camera).name() + "' was given on line " +
                  std::to_string(seen.first->second) + " already");
    }
    LandmarkObservation o;
    o.frame = frame;
    o.landmark = it->second;
    o.observation.camera = camera;
    if (Pixel(r, camera, &o.observation.pixel)) {
      out_.landmarks.push_back(o);
    } else {
      ++out_.missing_observations;
    }
  }

  // Tag observations with all 4 corners into detections[frame][camera], in (frame, camera, id)
  // order.
  void AssembleTags() {
    out_.detections.assign(out_.frames,
                           std::vector<std::vector<vision::TagDetection>>(rig_.size()));
    std::set<int> ids;
    for (const auto& [key, p] : tags_) {
      const auto [frame, camera, tag] = key;
      for (int k = 0; k < 4; ++k) {
        if (p.line[k] != 0) continue;
        const std::int64_t line = *std::max_element(p.line.begin(), p.line.end());
        throw Error::BadInputAtLine(t_.file, line,
                                    "tag " + std::to_string(tag) + " in frame " +
                                        std::to_string(frame) + ", camera '" +
                                        rig_.camera(camera).name() + "' has no row for corner " +
                                        std::to_string(k) + " (a tag needs all 4)");
      }
      ids.insert(tag);
      if (p.missing) {
        ++out_.missing_observations;
        continue;
      }
      vision::TagDetection d;
      d.id = tag;
      d.corners = p.corners;
      d.centre = (p.corners[0] + p.corners[1] + p.corners[2] + p.corners[3]) / 4.0;
      out_.detections[frame][camera].push_back(d);
    }
    out_.tag_ids.assign(ids.begin(), ids.end());
  }

  struct PendingTag {
    std::array<Eigen::Vector2d, 4> corners;
    std::array<std::int64_t, 4> line{0, 0, 0, 0};  // the row of each corner, 0 = none yet
    bool missing = false;
  };

  const TextTable& t_;
  const Rig& rig_;
  const double offset_;
  const Columns c_;
  std::unordered_map<std::string, int> camera_;
  std::unordered_map<std::string, int> landmark_;
  std::map<std::tuple<int, int, int>, PendingTag> tags_;    // (frame, camera, tag)
  std::map<std::tuple<int, int, int>, std::int64_t> seen_;  // (frame, camera, landmark) → line
  double max_coordinate_ = 0.0;
  ImportedObservations out_;
};

}  // namespace

ImportedObservations ParseObservationImport(std::string_view text, const std::string& path,
                                            const Rig& rig, PixelConvention pixels) {
  const TextTable table = ParseCsvTextTable(text, path);
  return Importer(table, rig, pixels).Run();
}

ImportedObservations ReadObservationImport(const std::string& path, const Rig& rig,
                                           PixelConvention pixels) {
  return ParseObservationImport(ReadFileToString(path), path, rig, pixels);
}

MarkerMap MarkerMapOfTags(const ImportedObservations& imported) {
  MarkerMap map;
  for (int id : imported.tag_ids) map.tags.push_back({id, "tag"});
  return map;
}

ReconstructionResult TriangulateImported(const ImportedObservations& imported, const Rig& rig,
                                         const MarkerMap& map, double fps,
                                         const TriangulationOptions& options) {
  if (imported.kind == ObservationTableKind::kTagCorners) {
    return TriangulateDetections(rig, map, imported.detections, fps, options);
  }
  return TriangulateObservations(rig, imported.landmark_names, imported.frames, imported.landmarks,
                                 fps, options);
}

}  // namespace kt::reconstruct
