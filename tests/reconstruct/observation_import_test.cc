// Observation tables of another detector (reconstruct/observation_import.h): both shapes, the
// three pixel conventions, and every malformed input, against tags and landmarks at known
// positions projected exactly by a rig of distorted cameras.
#include "kinetrace/reconstruct/observation_import.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "diagnose_steps_fixture.h"
#include "kinetrace/core/error.h"

namespace kt::reconstruct {
namespace {

using steptest::LookAtOrigin;

// Four cameras around the origin with radial distortion (k1 = −0.1).
Rig DistortedRig() {
  Rig rig;
  for (int c = 0; c < 4; ++c) {
    const double a = 2.0 * std::numbers::pi * c / 4 + 0.3;
    const Camera p = LookAtOrigin("cam" + std::to_string(c),
                                  Eigen::Vector3d(3.0 * std::cos(a), 3.0 * std::sin(a), 1.2));
    rig.Add(Camera(p.name(), p.width(), p.height(), 1000.0, 1000.0, 640.0, 400.0, 0.0,
                   DistortionModel::kRadialTangential, {-0.1, 0.02, 0.0, 0.0, 0.0}, p.rotation(),
                   p.translation()));
  }
  return rig;
}

// The 3-D corners (kinetrace order) of tag `id` at frame f: a 0.1 m tag facing up, moving.
std::array<Eigen::Vector3d, 4> TagCorners(int id, int f) {
  const Eigen::Vector3d c(0.15 * id - 0.6, 0.01 * f, 0.05 * id);
  const double h = 0.05;
  return {c + Eigen::Vector3d(-h, -h, 0), c + Eigen::Vector3d(h, -h, 0),
          c + Eigen::Vector3d(h, h, 0), c + Eigen::Vector3d(-h, h, 0)};
}

Eigen::Vector3d Keypoint(int l, int f) { return {0.2 * l - 0.3, 0.1 * std::sin(0.2 * f), 0.5}; }

// A tag-corner table of tags 3 and 7 over `frames` frames in every camera, pixels shifted
// to the convention (OpenCV pixel + `shift`).
std::string TagTable(const Rig& rig, int frames, double shift) {
  std::ostringstream os;
  os.precision(12);
  os << "frame,camera,tag,corner,u,v,score\n";
  for (int f = 0; f < frames; ++f) {
    for (std::size_t c = 0; c < rig.size(); ++c) {
      for (int id : {3, 7}) {
        const auto corners = TagCorners(id, f);
        for (int k = 0; k < 4; ++k) {
          const Eigen::Vector2d px = *rig.camera(c).Project(corners[k]);
          os << f << ',' << rig.camera(c).name() << ',' << id << ',' << k << ',' << px.x() + shift
             << ',' << px.y() + shift << ",0.9\n";
        }
      }
    }
  }
  return os.str();
}

// The kt::Error the table's parse throws (kBadInput, naming obs.csv), its message.
std::string ParseError(const std::string& text, const Rig& rig) {
  try {
    ParseObservationImport(text, "obs.csv", rig, PixelConvention::kOpenCv);
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
    EXPECT_EQ(e.file(), "obs.csv");
    return e.what();
  }
  ADD_FAILURE() << "no kt::Error for\n" << text;
  return "";
}

TEST(ObservationImport, PixelConventions) {
  EXPECT_EQ(PixelConventionFromString("one-based"), PixelConvention::kOneBased);
  EXPECT_EQ(PixelConventionFromString("matlab"), std::nullopt);
  EXPECT_EQ(PixelOffsetToOpenCv(PixelConvention::kOpenCv), 0.0);
  EXPECT_EQ(PixelOffsetToOpenCv(PixelConvention::kCorner), -0.5);
  EXPECT_EQ(PixelOffsetToOpenCv(PixelConvention::kOneBased), -1.0);
  for (PixelConvention c :
       {PixelConvention::kOpenCv, PixelConvention::kCorner, PixelConvention::kOneBased}) {
    EXPECT_EQ(PixelConventionFromString(ToString(c)), c);
  }
}

// Tag corners in each convention triangulate to the true corners and centres (to 1e-6 m): the
// centre landmark from the corners, the extra column ignored.
TEST(ObservationImport, TagCornersTriangulateToTheTruthInEveryConvention) {
  const Rig rig = DistortedRig();
  for (PixelConvention pc :
       {PixelConvention::kOpenCv, PixelConvention::kCorner, PixelConvention::kOneBased}) {
    const std::string text = TagTable(rig, 5, -PixelOffsetToOpenCv(pc));
    const ImportedObservations in = ParseObservationImport(text, "obs.csv", rig, pc);
    EXPECT_EQ(in.kind, ObservationTableKind::kTagCorners);
    EXPECT_EQ(in.frames, 5);
    EXPECT_EQ(in.rows, 5 * 4 * 2 * 4);
    EXPECT_EQ(in.tag_ids, (std::vector<int>{3, 7}));
    const MarkerMap map = MarkerMapOfTags(in);
    ASSERT_EQ(map.LandmarkNames().size(), 10u);
    EXPECT_EQ(map.LandmarkNames()[0], "tag_3_c");
    const ReconstructionResult r = TriangulateImported(in, rig, map, 50.0);
    EXPECT_DOUBLE_EQ(r.summary.valid_fraction, 1.0);
    EXPECT_EQ(r.summary.detections_per_camera, (std::vector<long>{10, 10, 10, 10}));
    for (int f = 0; f < 5; ++f) {
      for (int t = 0; t < 2; ++t) {
        const auto corners = TagCorners(t == 0 ? 3 : 7, f);
        const Eigen::Vector3d centre = (corners[0] + corners[1] + corners[2] + corners[3]) / 4;
        EXPECT_LT((r.landmarks.position(f, 5 * t) - centre).norm(), 1e-6) << ToString(pc);
        for (int k = 0; k < 4; ++k) {
          EXPECT_LT((r.landmarks.position(f, 5 * t + 1 + k) - corners[k]).norm(), 1e-6);
        }
      }
    }
    EXPECT_NEAR(r.landmarks.time_base().rate_hz(), 50.0, 0.0);
  }
}

// A marker map restricts the tags and names the landmarks by segment.
TEST(ObservationImport, MarkerMapSelectsAndNamesTags) {
  const Rig rig = DistortedRig();
  const ImportedObservations in =
      ParseObservationImport(TagTable(rig, 2, 0.0), "obs.csv", rig, PixelConvention::kOpenCv);
  MarkerMap map;
  map.tags = {{7, "thigh_r"}};
  map.corners = false;
  const ReconstructionResult r = TriangulateImported(in, rig, map, 100.0);
  ASSERT_EQ(r.landmarks.marker_names(), (std::vector<std::string>{"thigh_r_7_c"}));
  const auto corners = TagCorners(7, 1);
  EXPECT_LT(
      (r.landmarks.position(1, 0) - (corners[0] + corners[1] + corners[2] + corners[3]) / 4).norm(),
      1e-6);
}

// Named landmarks: names in order of first appearance, a missing u skipped and counted, the rest
// triangulated exactly; one camera's observation alone is not triangulated.
TEST(ObservationImport, LandmarksWithMissingValues) {
  const Rig rig = DistortedRig();
  std::ostringstream os;
  os.precision(12);
  os << "frame;camera;landmark;u;v\n";  // ';' as the delimiter
  for (int f = 0; f < 3; ++f) {
    for (int l : {1, 0}) {
      for (std::size_t c = 0; c < rig.size(); ++c) {
        const Eigen::Vector2d px = *rig.camera(c).Project(Keypoint(l, f));
        const bool missing = (f == 2 && l == 0 && c > 0);
        os << f << ';' << rig.camera(c).name() << ';' << (l ? "knee" : "ankle") << ';'
           << (missing ? std::string("nan") : std::to_string(px.x() + 1.0)) << ';' << px.y() + 1.0
           << '\n';
      }
    }
  }
  const ImportedObservations in =
      ParseObservationImport(os.str(), "kp.csv", rig, PixelConvention::kOneBased);
  EXPECT_EQ(in.kind, ObservationTableKind::kLandmarks);
  EXPECT_EQ(in.landmark_names, (std::vector<std::string>{"knee", "ankle"}));
  EXPECT_EQ(in.missing_observations, 3);
  EXPECT_EQ(in.landmarks.size(), 21u);
  const ReconstructionResult r = TriangulateImported(in, rig, MarkerMap(), 100.0);
  for (int f = 0; f < 3; ++f) {
    // std::to_string keeps 6 decimals: ~1e-6 px, well below 1e-5 m at 3 m.
    EXPECT_LT((r.landmarks.position(f, 0) - Keypoint(1, f)).norm(), 1e-5);
    if (f < 2) {
      EXPECT_LT((r.landmarks.position(f, 1) - Keypoint(0, f)).norm(), 1e-5);
    }
  }
  EXPECT_FALSE(r.landmarks.valid(2, 1));
  EXPECT_EQ(r.summary.detections_per_camera, (std::vector<long>{6, 5, 5, 5}));
}

TEST(ObservationImport, MalformedTablesNameTheFileAndLine) {
  const Rig rig = DistortedRig();
  const std::string head = "frame,camera,tag,corner,u,v\n";
  struct Case {
    std::string text;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"frame,camera,u,v\n0,cam0,1,2\n", "neither tag and corner columns nor a landmark column"},
      {"frame,camera,tag,corner,landmark,u,v\n", "both tag/corner and landmark columns"},
      {"frame,camera,landmark,v\n0,cam0,a,2\n", "no column 'u'"},
      {head, "has no rows"},
      {head + "-1,cam0,3,0,100,100\n", "obs.csv:2: column 1 (frame): '-1' is not an integer"},
      {head + "0.5,cam0,3,0,100,100\n", "'0.5' is not an integer"},
      {head + "0,camX,3,0,100,100\n", "camera 'camX' is not in the calibration (its cameras: cam0"},
      {head + "0,cam0,3,4,100,100\n", "column 4 (corner): '4' is not an integer in [0, 3]"},
      {head + "0,cam0,3,0,100,100\n0,cam0,3,0,101,100\n",
       "obs.csv:3: corner 0 of tag 3 in frame 0, camera 'cam0' was given on line 2 already"},
      {head + "0,cam0,3,0,100,100\n0,cam0,3,1,110,100\n0,cam0,3,3,100,110\n",
       "obs.csv:4: tag 3 in frame 0, camera 'cam0' has no row for corner 2"},
      {head + "0,cam0,3,0,inf,100\n", "column 5 (u): 'inf' is infinite"},
      {head + "0,cam0,3,0,abc,100\n", "column 5 (u)"},
      {head + "0,cam0,3,0,1930,100\n", "pixel (1930, 100) lies far outside the 1280 × 800 image"},
      {head + "0,cam0,3,0,100,-401\n", "pixel (100, -401) lies far outside"},
      {head + "0,cam0,3,0,0.5,0.5\n0,cam0,3,1,0.6,0.5\n0,cam0,3,2,0.6,0.6\n0,cam0,3,3,0.5,0.6\n",
       "normalised image coordinates"},
      {"frame,camera,landmark,u,v\n0,cam0,knee,100,100\n0,cam0,knee,100,100\n",
       "landmark 'knee' in frame 0, camera 'cam0' was given on line 2 already"},
      {"frame,camera,landmark,u,v\n0,cam0,,100,100\n", "empty landmark name"},
      {head + "0,cam0,3,0,100\n", "row has 5 cells, the header 6"},
  };
  for (const Case& c : cases) {
    const std::string e = ParseError(c.text, rig);
    EXPECT_NE(e.find(c.expected), std::string::npos) << e << "\n  expected: " << c.expected;
  }
}

// One corner without u skips the whole tag observation; its other corners are not used.
TEST(ObservationImport, AMissingCornerSkipsTheTag) {
  const Rig rig = DistortedRig();
  std::string text = TagTable(rig, 1, 0.0);
  const std::size_t row = text.find("0,cam1,7,2,");
  ASSERT_NE(row, std::string::npos);
  const std::size_t u = row + std::string("0,cam1,7,2,").size();
  text.replace(u, text.find(',', u) - u, "");
  const ImportedObservations in =
      ParseObservationImport(text, "obs.csv", rig, PixelConvention::kOpenCv);
  EXPECT_EQ(in.missing_observations, 1);
  EXPECT_EQ(in.detections[0][1].size(), 1u);
  EXPECT_EQ(in.detections[0][1][0].id, 3);
  EXPECT_EQ(in.detections[0][0].size(), 2u);
}

}  // namespace
}  // namespace kt::reconstruct
