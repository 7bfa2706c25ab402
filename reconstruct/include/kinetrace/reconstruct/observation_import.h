// 2-D observations from another detector: a CSV table of tag corners or named landmarks per
// frame and camera, read into what the reconstruction triangulates (`kinetrace reconstruct
// --observations`).
//
// Two table shapes, told apart by the header (extra columns are ignored; the delimiter and
// header rules are those of kt::ParseCsvTable):
//
//   frame,camera,tag,corner,u,v       tag corners: corner 0…3 in kinetrace's order (0 = top-left
//                                     of the upright tag, then clockwise as seen: top-right,
//                                     bottom-right, bottom-left); all 4 rows of a tag observation
//                                     must be present
//   frame,camera,landmark,u,v         named landmarks (keypoints of any detector)
//
// frame: integer ≥ 0 (frame f at f / fps); camera: a camera name of the calibration; u, v: pixels
// of the raw (distorted) image in the stated PixelConvention. An empty or NaN u or v is a missing
// observation (skipped; for a tag corner, the whole tag observation is skipped).
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kinetrace/core/rig.h"
#include "kinetrace/reconstruct/reconstruction.h"

namespace kt::reconstruct {

// Where a table's pixel (0, 0) is.
enum class PixelConvention {
  kOpenCv,    // the centre of the top-left pixel (kinetrace's own convention)
  kCorner,    // the top-left corner of the top-left pixel (libapriltag, OpenGL, Pillow)
  kOneBased,  // (1, 1) is the centre of the top-left pixel (MATLAB)
};
std::string_view ToString(PixelConvention convention);  // "opencv", "corner", "one-based"
std::optional<PixelConvention> PixelConventionFromString(std::string_view text);
// What to add to a pixel of that convention to get OpenCV's (0, −0.5 or −1 on both axes).
double PixelOffsetToOpenCv(PixelConvention convention);

enum class ObservationTableKind { kTagCorners, kLandmarks };
std::string_view ToString(ObservationTableKind kind);  // "tag corners", "landmarks"

struct ImportedObservations {
  ObservationTableKind kind = ObservationTableKind::kTagCorners;
  int frames = 0;  // the largest frame + 1
  // kTagCorners: detections[frame][camera], every camera of the rig; corners in OpenCV's
  // convention, centre the corners' mean, decision_margin and hamming 0.
  FrameDetections detections;
  std::vector<int> tag_ids;  // kTagCorners: every tag id of the table, ascending
  // kLandmarks: the names in order of first appearance and the observations (OpenCV pixels).
  std::vector<std::string> landmark_names;
  std::vector<LandmarkObservation> landmarks;
  long rows = 0;                  // data rows read
  long missing_observations = 0;  // rows (or tag observations) skipped for an empty/NaN u or v
};

// Reads the table. Throws kt::Error (kBadInput naming `path` and, where it applies, the line)
// for a header of neither shape, a frame that is not an integer in 0…10^8, a camera the rig does
// not have (listing the rig's), a tag id outside 0…10^6, a corner outside 0…3, a row given twice
// (same frame, camera and tag corner or landmark), a tag observation without all 4 corner rows,
// infinite or non-numeric u or v, a pixel outside its camera's image by more than half the
// image's width or height (a corner of a tag cut by the border may lie just outside), and a table
// whose every pixel lies within [0, 1.5] (normalised coordinates, not pixels). An empty table is
// an error too.
ImportedObservations ParseObservationImport(std::string_view text, const std::string& path,
                                            const Rig& rig, PixelConvention pixels);
ImportedObservations ReadObservationImport(const std::string& path, const Rig& rig,
                                           PixelConvention pixels);

// The marker map for a tag-corner table without one: every tag of the table, in id order, on a
// segment named "tag" (landmarks tag_<id>_c, tag_<id>_0 … _3), centre and corners.
MarkerMap MarkerMapOfTags(const ImportedObservations& imported);

// Triangulates what was imported: tag corners through `map` (TriangulateDetections; tags not in
// the map are ignored), landmarks by their names (TriangulateObservations). Frames at `fps`.
ReconstructionResult TriangulateImported(const ImportedObservations& imported, const Rig& rig,
                                         const MarkerMap& map, double fps,
                                         const TriangulationOptions& options = {});

}  // namespace kt::reconstruct
