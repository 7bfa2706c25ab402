// Tests of the calibration readers and writers: anipose / Pose2Sim TOML, caliscope, OpenCV YAML.
// The caliscope rig is checked against that tool's own independent data: its 3-D ChArUco points
// reprojected with the loaded cameras must land on the observed 2-D corners.
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_file.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/caliscope.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/opencv_yaml.h"
#include "kinetrace/core/rotation.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <tuple>

namespace kt {
namespace {

using Vec3 = Eigen::Vector3d;

Rig SampleRig() {
  Rig rig;
  rig.Add(Camera("A \"front\" \\ cam", 1920, 1080, 1501.25, 1499.75, 959.5, 539.5, 0.25,
                 DistortionModel::kRadialTangential,
                 {-0.1234567890123456789, 0.01, 1e-4, -2e-4, 0.001},
                 RotationFromRodrigues(Vec3(0.1, -2.9, 0.3)), Vec3(0.123456789, -1.5, 3.25)));
  rig.Add(Camera(
      "B", 1280, 720, 900.0, 901.0, 640.0, 360.0, 0.0, DistortionModel::kRadialTangential,
      {2.5, 1.2, 0.0015, -0.001, 0.05, 2.8, 2.1, 0.3},
      RotationFromRodrigues(Vec3(0.0, 0.0, std::numbers::pi - 1e-7)), Vec3(1.0 / 3.0, 2e-9, -7.0)));
  rig.Add(Camera("C", 800, 600, 300.0, 300.0, 400.0, 300.0, 0.0, DistortionModel::kFisheye,
                 {0.05, -0.01, 0.002, -0.0005}, RotationFromRodrigues(Vec3(1e-9, 0, 0)),
                 Vec3(0.0, 0.0, 0.0)));
  return rig;
}

void ExpectSameRig(const Rig& a, const Rig& b, double translation_rel_tol) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Camera& x = a.camera(i);
    const Camera& y = b.camera(i);
    EXPECT_EQ(x.name(), y.name());
    EXPECT_EQ(x.width(), y.width());
    EXPECT_EQ(x.height(), y.height());
    EXPECT_EQ(x.K(), y.K()) << x.name();
    EXPECT_EQ(x.model(), y.model());
    EXPECT_EQ(x.distortion(), y.distortion()) << x.name();
    EXPECT_LE((x.rotation() - y.rotation()).cwiseAbs().maxCoeff(), 1e-15) << x.name();
    EXPECT_LE((x.translation() - y.translation()).norm(),
              translation_rel_tol * x.translation().norm())
        << x.name();
  }
}

// ---------------------------------------------------------------------------------------------
// Calibration TOML.

TEST(CalibrationTomlTest, WriteReadRoundTripIsExact) {
  const Rig rig = SampleRig();
  CalibrationMetadata meta;
  meta.error_px = 0.8712345678901234;
  meta.adjusted = true;
  const std::string text = SerializeCalibrationToml(rig, LengthUnit::kMetre, &meta);
  EXPECT_NE(text.find("length_unit = \"m\""), std::string::npos) << text;
  CalibrationMetadata back_meta;
  const Rig back = ParseCalibrationToml(text, "round.toml", std::nullopt, &back_meta);
  ExpectSameRig(rig, back, 0.0);  // translation exact in metres
  EXPECT_EQ(back.source_unit(), LengthUnit::kMetre);
  EXPECT_EQ(back_meta.error_px, meta.error_px);
  EXPECT_EQ(back_meta.adjusted, true);
}

TEST(CalibrationTomlTest, WritesInMillimetresAndReadsBackTheSamePositions) {
  testing::TempDir dir;
  const Rig rig = SampleRig();
  const std::string path = dir.file("calib_mm.toml");
  WriteCalibrationToml(path, rig, LengthUnit::kMillimetre);
  const std::string text = ReadFileToString(path);
  EXPECT_NE(text.find("length_unit = \"mm\""), std::string::npos);
  EXPECT_NE(text.find("translation = [123.456789, -1500.0, 3250.0]"), std::string::npos) << text;
  const Rig back = ReadCalibrationToml(path);
  EXPECT_EQ(back.source_unit(), LengthUnit::kMillimetre);
  ExpectSameRig(rig, back, 1e-15);
  for (std::size_t i = 0; i < rig.size(); ++i) {
    EXPECT_LE((rig.camera(i).Centre() - back.camera(i).Centre()).norm(), 1e-14);
  }
}

constexpr char kNoUnit[] = R"([cam_0]
name = "A"
size = [1920, 1080]
matrix = [[1000.0, 0.0, 960.0], [0.0, 1000.0, 540.0], [0.0, 0.0, 1.0]]
distortions = [0.1, -0.01, 0.0, 0.0]
rotation = [0.0, 0.0, 1.5707963267948966]
translation = [1000.0, -250.0, 3000]

[metadata]
adjusted = false
error = 0.5
)";

TEST(CalibrationTomlTest, MissingUnitIsAnErrorNamingTheFile) {
  try {
    ParseCalibrationToml(kNoUnit, "freemocap_calib.toml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "freemocap_calib.toml");
    EXPECT_NE(e.message().find("translation unit unknown"), std::string::npos) << e.what();
    EXPECT_NE(e.message().find("add metadata.length_unit"), std::string::npos) << e.what();
    EXPECT_EQ(e.message().find("--units"), std::string::npos);  // no command has that option
    EXPECT_EQ(e.exit_code(), 3);
  }
}

TEST(CalibrationTomlTest, AssumedUnitConvertsAndHandWrittenValuesAreRead) {
  const Rig rig = ParseCalibrationToml(kNoUnit, "x.toml", LengthUnit::kMillimetre);
  ASSERT_EQ(rig.size(), 1u);
  const Camera& c = rig.camera(0);
  EXPECT_EQ(c.name(), "A");
  EXPECT_EQ(c.width(), 1920);
  EXPECT_EQ(c.fx(), 1000.0);
  EXPECT_EQ(c.cy(), 540.0);
  EXPECT_EQ(c.distortion(), (std::vector<double>{0.1, -0.01, 0.0, 0.0}));
  EXPECT_TRUE(c.translation().isApprox(Vec3(1.0, -0.25, 3.0), 1e-15));
  // Rodrigues (0, 0, π/2): a quarter turn about z.
  Eigen::Matrix3d expected;
  expected << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_LE((c.rotation() - expected).cwiseAbs().maxCoeff(), 1e-15);
  // The file's own unit wins when it agrees; a disagreement is an error.
  const std::string with_unit = std::string(kNoUnit) + "length_unit = \"mm\"\n";
  EXPECT_NO_THROW(ParseCalibrationToml(with_unit, "x.toml", LengthUnit::kMillimetre));
  EXPECT_THROW(ParseCalibrationToml(with_unit, "x.toml", LengthUnit::kMetre), Error);
}

TEST(CalibrationTomlTest, MalformedTomlGivesFileAndLine) {
  const std::string text = "[cam_0]\nname = \"A\"\nsize = [1920, 1080\nmatrix = 3\n";
  try {
    ParseCalibrationToml(text, "broken.toml", LengthUnit::kMetre);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), "broken.toml");
    ASSERT_TRUE(e.line().has_value()) << e.what();
    EXPECT_GE(*e.line(), 3);
    EXPECT_LE(*e.line(), 4);
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
  }
}

// Replaces the line starting with `key =` in kNoUnit by `replacement`.
std::string WithLine(const std::string& key, const std::string& replacement) {
  std::istringstream in(kNoUnit);
  std::string line, out;
  while (std::getline(in, line)) {
    out += (line.rfind(key + " =", 0) == 0 ? replacement : line) + "\n";
  }
  return out;
}

TEST(CalibrationTomlTest, WrongShapesAndValuesAreErrorsWithTheLine) {
  const std::pair<std::string, std::string> cases[] = {
      {"matrix", "matrix = [[1000.0, 0.0, 960.0], [0.0, 1000.0, 540.0]]"},
      {"matrix", "matrix = [[1000.0, 0.0], [0.0, 1000.0], [0.0, 0.0]]"},
      {"matrix", "matrix = [[1000.0, 0.0, 960.0], [0.0, 1000.0, 540.0], [0.0, 0.0, 2.0]]"},
      {"matrix", "matrix = [[-1000.0, 0.0, 960.0], [0.0, 1000.0, 540.0], [0.0, 0.0, 1.0]]"},
      {"matrix", "matrix = \"K\""},
      {"distortions", "distortions = [0.1, -0.01, 0.0]"},
      {"distortions", "distortions = [0.1, -0.01, 0.0, 0.0, 0.0, 0.0]"},
      {"distortions", "distortions = [0.1, -0.01, 0.0, 0.0, 0.0]\nfisheye = true"},
      {"distortions", "distortions = [0.1, \"x\", 0.0, 0.0]"},
      {"distortions", "distortions = [0.1, nan, 0.0, 0.0]"},
      {"rotation", "rotation = [0.0, 0.0]"},
      {"rotation", "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.1]]"},
      {"translation", "translation = [1.0, 2.0]"},
      {"size", "size = [1920]"},
      {"size", "size = [1920.5, 1080]"},
      {"size", "size = [0, 1080]"},
      {"name", "name = 5"},
  };
  for (const auto& [key, replacement] : cases) {
    const std::string text = WithLine(key, replacement);
    try {
      ParseCalibrationToml(text, "shape.toml", LengthUnit::kMetre);
      ADD_FAILURE() << "no error for: " << replacement;
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), "shape.toml") << replacement;
      EXPECT_TRUE(e.line().has_value()) << e.what();
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    }
  }
  // Missing keys and an empty file.
  EXPECT_THROW(ParseCalibrationToml(WithLine("matrix", ""), "m.toml", LengthUnit::kMetre), Error);
  EXPECT_THROW(ParseCalibrationToml("[metadata]\nlength_unit = \"m\"\n", "e.toml"), Error);
  EXPECT_THROW(ParseCalibrationToml(std::string(kNoUnit) + "length_unit = \"furlong\"\n", "u.toml"),
               Error);
}

TEST(CalibrationTomlTest, KeepsFileOrderAndAcceptsPose2SimStyleFloatsAndMatrixRotation) {
  std::string text;
  for (int i : {0, 2, 10, 1}) {
    text += "[cam_" + std::to_string(i) + "]\nname = \"cam" + std::to_string(i) +
            "\"\nsize = [ 1088.0, 1920.0]\n"
            "matrix = [ [ 1681.0, 0.0, 544.0], [ 0.0, 1674.0, 960.0], [ 0.0, 0.0, 1.0]]\n"
            "distortions = [ -0.046, 0.06, -0.0001, 0.0003]\n"
            "rotation = [ [ 0.0, -1.0, 0.0], [ 1.0, 0.0, 0.0], [ 0.0, 0.0, 1.0]]\n"
            "translation = [ 0.5, 0.25, 2.0]\nfisheye = false\n\n";
  }
  const Rig rig = ParseCalibrationToml(text, "p2s.toml", LengthUnit::kMetre);
  ASSERT_EQ(rig.size(), 4u);
  EXPECT_EQ(rig.camera(0).name(), "cam0");
  EXPECT_EQ(rig.camera(1).name(), "cam2");
  EXPECT_EQ(rig.camera(2).name(), "cam10");
  EXPECT_EQ(rig.camera(3).name(), "cam1");
  EXPECT_EQ(rig.camera(3).width(), 1088);
  EXPECT_EQ(rig.camera(3).height(), 1920);
  EXPECT_EQ(rig.camera(0).rotation()(0, 1), -1.0);
  // Duplicate names are rejected.
  std::string dup = text;
  dup.replace(dup.find("\"cam2\""), 6, "\"cam0\"");
  EXPECT_THROW(ParseCalibrationToml(dup, "dup.toml", LengthUnit::kMetre), Error);
}

// ---------------------------------------------------------------------------------------------
// caliscope.

std::string CaliscopeFile(const std::string& name) {
  return testing::SharedData("camera/caliscope_4cam_charuco/" + name);
}

TEST(CaliscopeTest, CameraArrayLoads) {
  const Rig rig = ReadCaliscopeCameras(CaliscopeFile("camera_array.toml"));
  ASSERT_EQ(rig.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    const Camera& c = rig.camera(i);
    EXPECT_EQ(c.name(), "cam_" + std::to_string(i));
    EXPECT_EQ(c.width(), 1280);
    EXPECT_EQ(c.height(), 720);
    EXPECT_TRUE(IsRotationMatrix(c.rotation(), 1e-12)) << c.name();
    EXPECT_EQ(c.distortion().size(), 5u);
  }
  const Camera& c0 = rig.camera(0);
  EXPECT_EQ(c0.fx(), 903.550124089999);
  EXPECT_EQ(c0.fy(), 907.8788668762852);
  EXPECT_EQ(c0.distortion()[0], -0.3320992998866297);
  EXPECT_EQ(c0.distortion()[4], 0.0665682301495769);
  EXPECT_EQ(c0.translation(), Vec3(0.17125994082321383, -0.03234536459937444, 1.208386461814154));
  EXPECT_EQ(c0.rotation()(2, 1), -0.716739936981879);
  EXPECT_EQ(rig.camera(3).cx(), 657.2701926797533);
}

TEST(CaliscopeTest, ConfigTomlHoldsTheSameCameras) {
  const Rig a = ReadCaliscopeCameras(CaliscopeFile("camera_array.toml"));
  const Rig b = ReadCaliscopeCameras(CaliscopeFile("config.toml"));
  ExpectSameRig(a, b, 0.0);
}

TEST(CaliscopeTest, RigGeometryIsPlausible) {
  const Rig rig = ReadCaliscopeCameras(CaliscopeFile("camera_array.toml"));
  // The point closest (least squares) to all four optical axes: Σ (I − u uᵀ)(X − C) = 0.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Vec3 b = Vec3::Zero();
  for (const Camera& c : rig.cameras()) {
    EXPECT_NEAR(c.OpticalAxis().norm(), 1.0, 1e-12);
    const Eigen::Matrix3d P =
        Eigen::Matrix3d::Identity() - c.OpticalAxis() * c.OpticalAxis().transpose();
    A += P;
    b += P * c.Centre();
  }
  const Vec3 focus = A.ldlt().solve(b);
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const Camera& c = rig.camera(i);
    for (std::size_t j = i + 1; j < rig.size(); ++j) {
      const double distance = (c.Centre() - rig.camera(j).Centre()).norm();
      EXPECT_LT(distance, 2.0) << c.name() << "–" << rig.camera(j).name();
      EXPECT_GT(distance, 0.1);
    }
    const Vec3 w = focus - c.Centre();
    const double depth = w.dot(c.OpticalAxis());
    const double off_axis = (w - depth * c.OpticalAxis()).norm();
    std::printf("  %s: common focus %.3f m in front, %.3f m off the optical axis\n",
                c.name().c_str(), depth, off_axis);
    EXPECT_GT(depth, 0.3) << c.name();  // in front of every camera
    EXPECT_LT(depth, 2.0) << c.name();
    EXPECT_LT(off_axis, 0.3) << c.name();
  }
  // The board (caliscope's own 3-D corners) is where the cameras look.
  Vec3 board = Vec3::Zero();
  int n = 0;
  std::ifstream in(CaliscopeFile("xyz_CHARUCO.csv"));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::stringstream s(line);
    std::string cell;
    double v[6];
    for (double& x : v) {
      std::getline(s, cell, ',');
      x = std::stod(cell);
    }
    board += Vec3(v[3], v[4], v[5]);
    ++n;
  }
  ASSERT_GT(n, 0);
  board /= n;
  std::printf("  focus (%.3f, %.3f, %.3f), board centroid (%.3f, %.3f, %.3f)\n", focus.x(),
              focus.y(), focus.z(), board.x(), board.y(), board.z());
  EXPECT_LT((focus - board).norm(), 0.5);
}

std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> cells;
    std::stringstream s(line);
    std::string cell;
    while (std::getline(s, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

// Reprojection RMS (px) of caliscope's own 3-D points (xyz_CHARUCO.csv, world frame, metres)
// against its observed 2-D corners (xy_CHARUCO.csv), matched by (sync_index, object_id,
// keypoint_id); per camera in `per_camera`. `edit` may alter each camera first.
double CaliscopeReprojectionRms(const std::function<void(Camera&)>& edit,
                                std::vector<double>* per_camera = nullptr, double shift = 0.0) {
  Rig rig = ReadCaliscopeCameras(CaliscopeFile("camera_array.toml"));
  std::map<std::tuple<int, int, int>, Vec3> points;
  for (const auto& r : ReadCsv(CaliscopeFile("xyz_CHARUCO.csv"))) {
    if (r.size() < 6) ADD_FAILURE() << "short row in xyz_CHARUCO.csv";
    if (r.size() < 6) return NAN;
    points[{std::stoi(r[0]), std::stoi(r[1]), std::stoi(r[2])}] =
        Vec3(std::stod(r[3]), std::stod(r[4]), std::stod(r[5]));
  }
  std::vector<Camera> cams = rig.cameras();
  for (Camera& c : cams) edit(c);
  std::vector<double> sum_sq(cams.size(), 0.0);
  std::vector<int> count(cams.size(), 0);
  for (const auto& r : ReadCsv(CaliscopeFile("xy_CHARUCO.csv"))) {
    if (r.size() < 6) ADD_FAILURE() << "short row in xy_CHARUCO.csv";
    if (r.size() < 6) return NAN;
    const auto it = points.find({std::stoi(r[0]), std::stoi(r[2]), std::stoi(r[3])});
    if (it == points.end()) continue;
    const auto cam = static_cast<std::size_t>(std::stoi(r[1]));
    if (cam >= cams.size()) ADD_FAILURE() << "unknown camera " << cam;
    if (cam >= cams.size()) return NAN;
    const auto pixel = cams[cam].Project(it->second);
    if (!pixel) ADD_FAILURE() << "a board corner projects behind camera " << cam;
    if (!pixel) return NAN;
    const Eigen::Vector2d observed(std::stod(r[4]) + shift, std::stod(r[5]) + shift);
    sum_sq[cam] += (*pixel - observed).squaredNorm();
    ++count[cam];
  }
  double total = 0.0;
  int n = 0;
  if (per_camera) per_camera->clear();
  for (std::size_t c = 0; c < cams.size(); ++c) {
    if (per_camera) per_camera->push_back(std::sqrt(sum_sq[c] / count[c]));
    total += sum_sq[c];
    n += count[c];
  }
  return std::sqrt(total / n);
}

TEST(CaliscopeTest, ToolsOwnThreeDPointsReprojectOntoTheObservedCorners) {
  // Every one of the 2175 observations has a 3-D point. The data's own consistency limits the
  // RMS: an optimal (Gauss–Newton) triangulation of every corner from these same cameras and
  // observations gives 1.58 px, so caliscope's points cannot do much better than that; the
  // per-camera "error" values in camera_array.toml (0.33–0.54 px) are intrinsic-calibration
  // errors, not the rig's reprojection error.
  std::vector<double> per_camera;
  const double rms = CaliscopeReprojectionRms([](Camera&) {}, &per_camera);
  for (std::size_t c = 0; c < per_camera.size(); ++c) {
    std::printf("  cam_%zu: reprojection RMS %.3f px\n", c, per_camera[c]);
    EXPECT_LT(per_camera[c], 2.5);
  }
  std::printf("  all cameras: reprojection RMS %.3f px\n", rms);
  EXPECT_LT(rms, 2.0);
  EXPECT_GT(rms, 0.1);  // the points are not the observations themselves

  // The model's conventions are the ones that fit best: dropping the distortion, swapping the
  // tangential coefficients, or shifting the pixel origin by half a pixel all fit worse.
  const double no_distortion = CaliscopeReprojectionRms([](Camera& c) {
    c.set_distortion(DistortionModel::kRadialTangential, {0, 0, 0, 0, 0});
  });
  const double swapped_p = CaliscopeReprojectionRms([](Camera& c) {
    auto d = c.distortion();
    std::swap(d[2], d[3]);
    c.set_distortion(c.model(), d);
  });
  const double plus_half = CaliscopeReprojectionRms([](Camera&) {}, nullptr, 0.5);
  const double minus_half = CaliscopeReprojectionRms([](Camera&) {}, nullptr, -0.5);
  std::printf("  alternatives: no distortion %.3f, p1<->p2 %.3f, +0.5 px %.3f, -0.5 px %.3f\n",
              no_distortion, swapped_p, plus_half, minus_half);
  EXPECT_GT(no_distortion, rms * 1.5);
  EXPECT_GT(swapped_p, rms * 1.1);
  EXPECT_GT(plus_half, rms * 1.05);
  EXPECT_GT(minus_half, rms * 1.05);
}

TEST(CaliscopeTest, MalformedFilesAreErrors) {
  EXPECT_THROW(ParseCaliscopeCameras("[cameras.0\n", "c.toml"), Error);
  EXPECT_THROW(ParseCaliscopeCameras("[charuco]\ncolumns = 4\n", "c.toml"), Error);
  try {
    ParseCaliscopeCameras(
        "[cameras.0]\nsize = [1280, 720]\nmatrix = [[900.0, 0.0, 640.0], [0.0, 900.0, 360.0]]\n"
        "distortions = [0.0, 0.0, 0.0, 0.0, 0.0]\n"
        "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n"
        "translation = [0.0, 0.0, 0.0]\n",
        "c.toml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.line(), 3);
    EXPECT_EQ(e.file(), "c.toml");
  }
}

// ---------------------------------------------------------------------------------------------
// OpenCV YAML.

std::string TutorialFile(const std::string& name) {
  return testing::SharedData("camera/opencv_charuco_tutorial/" + name);
}

TEST(OpenCvYamlTest, ReadsTheCharucoTutorialCamera) {
  const Camera c = ReadOpenCvYamlCamera(TutorialFile("tutorial_camera_charuco.yml"));
  EXPECT_EQ(c.name(), "tutorial_camera_charuco");
  EXPECT_EQ(c.width(), 640);
  EXPECT_EQ(c.height(), 480);
  EXPECT_EQ(c.fx(), 452.51072219637672);
  EXPECT_EQ(c.fy(), 456.76707935146891);
  EXPECT_EQ(c.cx(), 317.70297317353277);
  EXPECT_EQ(c.cy(), 277.75155919135995);
  EXPECT_EQ(c.skew(), 0.0);
  ASSERT_EQ(c.distortion().size(), 5u);
  EXPECT_EQ(c.distortion()[0], 0.12136925618707872);
  EXPECT_EQ(c.distortion()[4], 2.9542589406810080);
  EXPECT_EQ(c.model(), DistortionModel::kRadialTangential);
  EXPECT_EQ(c.translation(), Vec3::Zero());
}

TEST(OpenCvYamlTest, ReadsTheParamsFileWithoutImageSizeOrDocumentMarker) {
  // 5×1 coefficients, no "---", no image size.
  const Camera c = ReadOpenCvYamlCamera(TutorialFile("tutorial_camera_params.yml"));
  EXPECT_EQ(c.width(), 0);
  EXPECT_EQ(c.height(), 0);
  EXPECT_EQ(c.fx(), 628.158);
  EXPECT_EQ(c.cy(), 260.908);
  EXPECT_EQ(c.distortion(), (std::vector<double>{0.0995485, -0.206384, 0.00754589, 0.00336531, 0}));
}

TEST(OpenCvYamlTest, DetectorParamsParseButHaveNoCamera) {
  // A FileStorage file with comments and many scalars, but no camera_matrix.
  try {
    ReadOpenCvYamlCamera(TutorialFile("detector_params.yml"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("no camera_matrix"), std::string::npos) << e.what();
  }
}

TEST(OpenCvYamlTest, WriteReadRoundTripWithPoseAndUnit) {
  testing::TempDir dir;
  const Rig rig = SampleRig();
  for (const Camera& cam : rig.cameras()) {
    const std::string path = dir.file("cam.yml");
    WriteOpenCvYamlCamera(path, cam, LengthUnit::kCentimetre);
    const Camera back = ReadOpenCvYamlCamera(path);
    EXPECT_EQ(back.name(), cam.name());
    EXPECT_EQ(back.width(), cam.width());
    EXPECT_EQ(back.K(), cam.K());
    EXPECT_EQ(back.model(), cam.model());
    EXPECT_EQ(back.distortion(), cam.distortion());
    EXPECT_EQ(back.rotation(), cam.rotation());  // written as a matrix: exact
    EXPECT_LE((back.translation() - cam.translation()).norm(), 1e-15 * cam.translation().norm());
  }
}

constexpr char kYaml[] = R"(%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 320., 0.,
       500., 240., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 4
   dt: d
   data: [ -0.2, 0.05, 0., 0. ]
rvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 0., 0., 1.5707963267948966 ]
tvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 100., 200., 3000. ]
)";

TEST(OpenCvYamlTest, PoseNeedsAUnit) {
  try {
    ParseOpenCvYamlCamera(kYaml, "pose.yml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("translation unit unknown"), std::string::npos) << e.what();
    EXPECT_EQ(e.file(), "pose.yml");
  }
  const Camera c = ParseOpenCvYamlCamera(kYaml, "pose.yml", LengthUnit::kMillimetre);
  EXPECT_TRUE(c.translation().isApprox(Vec3(0.1, 0.2, 3.0), 1e-15));
  EXPECT_NEAR(c.rotation()(1, 0), 1.0, 1e-15);
  EXPECT_EQ(c.name(), "pose");
  const Camera m = ParseOpenCvYamlCamera(std::string(kYaml) + "length_unit: \"m\"\n", "p.yml");
  EXPECT_EQ(m.translation(), Vec3(100.0, 200.0, 3000.0));
}

// Replaces the first occurrence of `from` in kYaml.
std::string YamlWith(const std::string& from, const std::string& to) {
  std::string s = kYaml;
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

TEST(OpenCvYamlTest, MalformedFilesAreErrorsWithTheLine) {
  struct Case {
    std::string from, to;
    int line;  // expected line, 0 = any / none
  };
  const Case cases[] = {
      {"%YAML:1.0", "YAML:1.0", 1},
      {"   dt: d\n   data: [ 500.", "\tdt: d\n   data: [ 500.", 8},
      {"1. ]\ndistortion", "1. \ndistortion", 0},                // unterminated flow
      {"0., 0., 1. ]", "0., 0. ]", 9},                           // 8 values for 3×3
      {"   rows: 1\n   cols: 4", "   rows: 2\n   cols: 4", 15},  // data count mismatch
      {"cols: 4", "cols: 3", 15},                                // 3 coefficients
      {"   rows: 3\n   cols: 3", "   rows: 3\n   cols: 2", 0},   // 3×2 camera matrix
      {"image_width: 640", "image_width: 64.5", 3},
      {"image_width: 640", "image_width: \"640\"", 3},
      {"image_height: 480\n", "image_height: 480\nimage_height: 480\n", 5},  // duplicate key
      {"data: [ -0.2", "data: [ &a -0.2", 0},
      {"camera_matrix: !!opencv-matrix", "camera_matrix: 5", 0},
      {"image_width: 640", "image_width: |", 3},
      {"   dt: d\n   data: [ -0.2", "   dt: q\n   data: [ -0.2", 14},
      {"  rows: 3\n   cols: 3", "  rows: 3\n     cols: 3", 7},  // bad indentation
  };
  for (const Case& c : cases) {
    const std::string text = YamlWith(c.from, c.to);
    try {
      ParseOpenCvYamlCamera(text, "bad.yml", LengthUnit::kMetre);
      ADD_FAILURE() << "no error for: " << c.to;
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), "bad.yml") << c.to;
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
      if (c.line) {
        EXPECT_EQ(e.line(), c.line) << c.to << ": " << e.what();
      }
    }
  }
  EXPECT_THROW(ParseOpenCvYamlCamera("", "empty.yml"), Error);
  EXPECT_THROW(ParseOpenCvYamlCamera("%YAML:1.0\n---\n", "empty.yml"), Error);
}

TEST(OpenCvYamlTest, ParsesOtherFileStorageConstructs) {
  // Nested mappings, block sequences, flow mappings and quoted strings (not used, but legal).
  const std::string extra = std::string(kYaml) +
                            "length_unit: 'mm'\n"
                            "board:\n"
                            "   size: [ 5, 7 ]\n"
                            "   names:\n"
                            "      - \"a # not a comment\"\n"
                            "      - b\n"
                            "   point: { x: 1, y: 2 }   # comment\n"
                            "views:\n"
                            "   - { id: 1 }\n"
                            "   -\n"
                            "      id: 2\n"
                            "   - id: 3\n"
                            "     ok: 1\n"
                            "camera_name: \"cam \\\"q\\\"\"\n";
  const Camera c = ParseOpenCvYamlCamera(extra, "extra.yml");
  EXPECT_EQ(c.name(), "cam \"q\"");
  EXPECT_TRUE(c.translation().isApprox(Vec3(0.1, 0.2, 3.0), 1e-15));
}

// ---------------------------------------------------------------------------------------------
// The missing-value rule (README "Missing values"): in calibration parameters NaN and infinity
// are always errors naming the file and line.

// Expects ParseCalibrationToml(text) to throw kBadInput naming `file` and `line`.
void ExpectCalibrationError(const std::string& text, const std::string& file, int line) {
  try {
    ParseCalibrationToml(text, file, LengthUnit::kMetre);
    ADD_FAILURE() << "no error for:\n" << text;
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
    EXPECT_EQ(e.file(), file) << e.what();
    EXPECT_EQ(e.line(), line) << e.what();
  }
}

TEST(MissingValueRule, CalibrationTomlRejectsNaNAndInfinityEverywhere) {
  ExpectCalibrationError(WithLine("error", "error = nan"), "err.toml", 11);
  ExpectCalibrationError(WithLine("error", "error = -inf"), "err.toml", 11);
  ExpectCalibrationError(WithLine("matrix",
                                  "matrix = [[nan, 0.0, 960.0], [0.0, 1000.0, 540.0], "
                                  "[0.0, 0.0, 1.0]]"),
                         "k.toml", 4);
  ExpectCalibrationError(WithLine("translation", "translation = [1.0, inf, 3.0]"), "t.toml", 7);
}

TEST(MissingValueRule, CalibrationTomlWriterLeavesOutAnUnknownError) {
  const Rig rig = ParseCalibrationToml(kNoUnit, "x.toml", LengthUnit::kMetre);
  CalibrationMetadata meta;
  meta.error_px = std::numeric_limits<double>::quiet_NaN();
  const std::string text = SerializeCalibrationToml(rig, LengthUnit::kMetre, &meta);
  EXPECT_EQ(text.find("error ="), std::string::npos) << text;
  CalibrationMetadata back;
  ParseCalibrationToml(text, "x.toml", std::nullopt, &back);
  EXPECT_FALSE(back.error_px.has_value());
}

TEST(MissingValueRule, CaliscopeRejectsNaNAndInfinity) {
  const std::string head = "[cameras.0]\nsize = [1280, 720]\n";
  const std::string tail =
      "distortions = [0.0, 0.0, 0.0, 0.0, 0.0]\n"
      "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n"
      "translation = [0.0, 0.0, 0.0]\n";
  for (const char* bad : {"nan", "inf", "-inf"}) {
    const std::string text = head + "matrix = [[900.0, 0.0, 640.0], [0.0, " + bad +
                             ", 360.0], [0.0, 0.0, 1.0]]\n" + tail;
    try {
      ParseCaliscopeCameras(text, "cs.toml");
      ADD_FAILURE() << bad;
    } catch (const Error& e) {
      EXPECT_EQ(e.file(), "cs.toml") << e.what();
      EXPECT_EQ(e.line(), 3) << e.what();
    }
  }
}

TEST(MissingValueRule, OpenCvYamlRejectsNaNInfinityAndOverflow) {
  for (const char* bad : {".nan", "nan", ".inf", "-.Inf", "inf", "1e999"}) {
    const std::string text = YamlWith("data: [ -0.2,", std::string("data: [ ") + bad + ",");
    try {
      ParseOpenCvYamlCamera(text, "cv.yml", LengthUnit::kMetre);
      ADD_FAILURE() << bad;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput) << e.what();
      EXPECT_EQ(e.file(), "cv.yml") << e.what();
      EXPECT_EQ(e.line(), 15) << bad << ": " << e.what();
    }
  }
  try {
    ParseOpenCvYamlCamera(YamlWith("image_width: 640", "image_width: .nan"), "cv.yml");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.line(), 3) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Any calibration format, for intrinsics (calibration_file.h).

TEST(CalibrationFileTest, DetectsEveryFormat) {
  for (const char* name : {"camera_array.toml", "config.toml"}) {
    const std::string path = CaliscopeFile(name);
    EXPECT_EQ(DetectCalibrationFormat(path, ReadFileToString(path)), CalibrationFormat::kCaliscope)
        << name;
  }
  EXPECT_EQ(DetectCalibrationFormat("a.toml", SerializeCalibrationToml(SampleRig())),
            CalibrationFormat::kCalibrationToml);
  EXPECT_EQ(DetectCalibrationFormat("cam.yml", ""), CalibrationFormat::kOpenCvYaml);
  EXPECT_EQ(DetectCalibrationFormat("cam.YAML", ""), CalibrationFormat::kOpenCvYaml);
  // A calibration TOML that merely mentions "cameras." in a string stays a calibration TOML.
  EXPECT_EQ(DetectCalibrationFormat("a.toml", "[cam_0]\nname = \"[cameras.0]\"\n"),
            CalibrationFormat::kCalibrationToml);
  const std::string e =
      testing::ErrorMessage([] { DetectCalibrationFormat("cam.json", "{}"); }, Error::Kind::kUsage);
  EXPECT_NE(e.find("cam.json"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown calibration file type '.json'"), std::string::npos) << e;
}

// caliscope's files (metres by definition), a TOML and an OpenCV YAML camera without a stated
// unit, and several files at once give the cameras their own readers give.
TEST(CalibrationFileTest, ReadsIntrinsicsFromEveryFormat) {
  const Rig caliscope = ReadCaliscopeCameras(CaliscopeFile("camera_array.toml"));
  ExpectSameRig(ReadCameraIntrinsics({CaliscopeFile("camera_array.toml")}), caliscope, 0.0);
  ExpectSameRig(ReadCameraIntrinsics({CaliscopeFile("config.toml")}),
                ReadCaliscopeCameras(CaliscopeFile("config.toml")), 0.0);

  testing::TempDir dir;
  std::string toml = SerializeCalibrationToml(SampleRig(), LengthUnit::kMillimetre);
  toml.erase(toml.find("length_unit"),
             toml.find('\n', toml.find("length_unit")) - toml.find("length_unit"));
  ASSERT_EQ(toml.find("length_unit"), std::string::npos);
  WriteFileAtomically(dir.file("nounit.toml"), toml);
  EXPECT_THROW(ReadCalibrationToml(dir.file("nounit.toml")), Error);
  const Rig from_toml = ReadCameraIntrinsics({dir.file("nounit.toml")});
  ASSERT_EQ(from_toml.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(from_toml.camera(i).K(), SampleRig().camera(i).K());
    EXPECT_EQ(from_toml.camera(i).distortion(), SampleRig().camera(i).distortion());
  }

  const std::string tutorial =
      testing::SharedData("camera/opencv_charuco_tutorial/tutorial_camera_charuco.yml");
  std::string yaml = SerializeOpenCvYamlCamera(SampleRig().camera(1));
  yaml.erase(yaml.find("length_unit"));
  WriteFileAtomically(dir.file("b.yaml"), yaml);
  const Rig several = ReadCameraIntrinsics({tutorial, dir.file("b.yaml")});
  ASSERT_EQ(several.size(), 2u);
  EXPECT_EQ(several.camera(0).name(), "tutorial_camera_charuco");
  EXPECT_EQ(several.camera(0).K(), ReadOpenCvYamlCamera(tutorial).K());
  EXPECT_EQ(several.camera(1).name(), "B");
  EXPECT_EQ(several.camera(1).K(), SampleRig().camera(1).K());
  EXPECT_EQ(several.camera(1).distortion(), SampleRig().camera(1).distortion());

  const std::string twice = testing::ErrorMessage(
      [&] {
        ReadCameraIntrinsics({dir.file("b.yaml"), dir.file("nounit.toml")});
      },
      Error::Kind::kBadInput);
  EXPECT_NE(twice.find("camera 'B' is in '" + dir.file("b.yaml") + "' too"), std::string::npos)
      << twice;
  EXPECT_THROW(ReadCameraIntrinsics({}), Error);
}

}  // namespace
}  // namespace kt
