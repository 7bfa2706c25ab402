// `kinetrace reconstruct --observations`: another detector's 2-D observations through the command
// line — outputs that diagnose reads, and errors that name the option or the file and its line
// with nothing written.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>

#include "cli_support.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/rig.h"

namespace kt {
namespace {

namespace fs = std::filesystem;
using testing::Quote;
using testing::RunKinetrace;

// Three cameras 3 m from the origin, looking at it (1000 px focal length, 1280 × 800).
Rig ThreeCameras() {
  Rig rig;
  for (int c = 0; c < 3; ++c) {
    const double a = 2.0 * std::numbers::pi * c / 3;
    const Eigen::Vector3d centre(3.0 * std::cos(a), 3.0 * std::sin(a), 1.0);
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitZ().cross(z).normalized();
    Eigen::Matrix3d r;
    r.row(0) = x.transpose();
    r.row(1) = z.cross(x).transpose();
    r.row(2) = z.transpose();
    rig.Add(Camera("side" + std::to_string(c), 1280, 800, 1000.0, 1000.0, 640.0, 400.0, 0.0,
                   DistortionModel::kRadialTangential, {-0.05, 0.0, 0.0, 0.0, 0.0}, r,
                   -r * centre));
  }
  return rig;
}

Eigen::Vector3d Knee(int f) { return {0.1 * std::sin(0.1 * f), 0.0, 0.5}; }
Eigen::Vector3d Ankle(int f) { return {0.0, 0.3 * std::sin(0.05 * f), 0.1}; }

struct Fixture {
  testing::TempDir dir;
  Rig rig = ThreeCameras();
  std::string calibration = dir.file("calibration.toml");
  std::string table = dir.file("keypoints.csv");

  // A landmark table over `frames` frames, pixels in the one-based convention with Gaussian
  // noise of `noise_px` per coordinate (seeded).
  explicit Fixture(int frames = 20, double noise_px = 0.0) {
    std::mt19937 rng(7);
    std::normal_distribution<double> noise(0.0, noise_px);
    WriteCalibrationToml(calibration, rig);
    std::ofstream os(table);
    os.precision(12);
    os << "frame,camera,landmark,u,v,likelihood\n";
    for (int f = 0; f < frames; ++f) {
      for (std::size_t c = 0; c < rig.size(); ++c) {
        for (int l = 0; l < 2; ++l) {
          Eigen::Vector2d px = *rig.camera(c).Project(l ? Ankle(f) : Knee(f));
          if (noise_px > 0.0) px += Eigen::Vector2d(noise(rng), noise(rng));
          os << f << ',' << rig.camera(c).name() << ',' << (l ? "ankle" : "knee") << ','
             << px.x() + 1.0 << ',' << px.y() + 1.0 << ",0.99\n";
        }
      }
    }
  }
  std::string Args(const std::string& extra) const {
    return "reconstruct --observations " + Quote(table) + " --calibration " + Quote(calibration) +
           " " + extra;
  }
};

TEST(ReconstructObservationsCli, TriangulatesALandmarkTable) {
  Fixture fx;
  const std::string out = fx.dir.file("out/landmarks.c3d");
  const std::string report = fx.dir.file("out/reconstruct.json");
  const auto r = RunKinetrace(fx.Args("--pixels one-based --fps 50 --out " + Quote(out) +
                                      " --report " + Quote(report) + " --unit m"));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const C3dFile c3d = ReadC3d(out);
  ASSERT_EQ(c3d.data.marker_names(), (std::vector<std::string>{"knee", "ankle"}));
  EXPECT_NEAR(c3d.data.time_base().rate_hz(), 50.0, 1e-9);
  for (int f = 0; f < 20; ++f) {
    EXPECT_LT((c3d.data.position(f, 0) - Knee(f)).norm(), 1e-6);
    EXPECT_LT((c3d.data.position(f, 1) - Ankle(f)).norm(), 1e-6);
  }
  std::ifstream in(report);
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["observations_file"], fx.table);
  EXPECT_EQ(j["frames"], 20);
  EXPECT_DOUBLE_EQ(j["valid_fraction"].get<double>(), 1.0);
  EXPECT_TRUE(fs::exists(fx.dir.file("out/landmarks_residuals.csv")));

  // The same table read as OpenCV pixels is 1 px off in every camera: the points still
  // triangulate, but not onto the truth.
  const std::string shifted = fx.dir.file("shifted.c3d");
  ASSERT_EQ(RunKinetrace(fx.Args("--pixels opencv --fps 50 -q --unit m --out " + Quote(shifted)))
                .exit_code,
            0);
  EXPECT_GT((ReadC3d(shifted).data.position(0, 0) - Knee(0)).norm(), 1e-4);
}

// The decision stage reads what an imported table gives: 0.3 px of random noise is random, with
// the noise estimated near 0.3 px.
TEST(ReconstructObservationsCli, DiagnoseReadsTheImportedReconstruction) {
  Fixture fx(150, 0.3);
  const std::string out = fx.dir.file("lm.c3d");
  const auto rec = RunKinetrace(fx.Args("--pixels one-based --fps 100 -q --out " + Quote(out)));
  ASSERT_EQ(rec.exit_code, 0) << rec.all;
  const std::string report = fx.dir.file("diagnosis.json");
  const auto r = RunKinetrace("diagnose " + Quote(out) + " --residuals " +
                              Quote(fx.dir.file("lm_residuals.csv")) + " --calibration " +
                              Quote(fx.calibration) + " --report " + Quote(report) + " -q");
  EXPECT_EQ(r.exit_code, 0) << r.all;
  std::ifstream in(report);
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_NEAR(j["noise_px"].get<double>(), 0.3, 0.06) << j.dump(1).substr(0, 2000);
}

TEST(ReconstructObservationsCli, ErrorsNameTheOptionOrTheFileAndWriteNothing) {
  Fixture fx;
  const std::string out = fx.dir.file("x.c3d");
  const std::string o = " --out " + Quote(out);
  auto r = RunKinetrace(fx.Args("--fps 50" + o));
  EXPECT_EQ(r.exit_code, 2) << r.all;
  EXPECT_NE(r.all.find("--observations needs --pixels"), std::string::npos) << r.all;
  r = RunKinetrace(fx.Args("--pixels corner" + o));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.all.find("give --fps"), std::string::npos) << r.all;
  r = RunKinetrace(fx.Args("--pixels matlab --fps 50" + o));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.all.find("--pixels"), std::string::npos) << r.all;
  r = RunKinetrace("reconstruct --calibration " + Quote(fx.calibration) +
                   " --footage a.mkv b.mkv c.mkv --markers m.toml --pixels opencv" + o);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.all.find("--pixels is the convention of an --observations table"), std::string::npos)
      << r.all;
  r = RunKinetrace(fx.Args("--pixels opencv --fps 50 --full-frame" + o));
  EXPECT_EQ(r.exit_code, 2);
  r = RunKinetrace(fx.Args("--pixels opencv --fps 50 --out " + Quote(fx.table)));
  EXPECT_EQ(r.exit_code, 2) << r.all;  // the output would overwrite the input

  // A camera the calibration does not have: bad input at its line.
  std::ofstream(fx.table, std::ios::app) << "3,side9,knee,100,100,0.5\n";
  r = RunKinetrace(fx.Args("--pixels opencv --fps 50" + o));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find(fx.table + ":122: camera 'side9' is not in the calibration"),
            std::string::npos)
      << r.all;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(fx.dir.file("x_residuals.csv")));
}

}  // namespace
}  // namespace kt
