// End-to-end tests of C3D files with a ROTATION group: `info` lists the rotations, `convert`
// keeps them C3D to C3D (rotated with --up) and says when TRC/CSV output cannot hold them, and
// the commands that need markers reject a rotation-only file naming it.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "core/c3d_test_builder.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/file_util.h"
#include "test_support.h"

namespace {

using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::SharedData;
using kt::testing::TempDir;

// A rotation-only file (2 rotations "PELVIS", "THIGH", 3 frames at 50 Hz, 2 samples per frame)
// or one with 2 points and an analog channel as well, written into `dir`.
std::string WriteRotationFile(const TempDir& dir, const std::string& name, int points) {
  const std::string path = dir.file(name);
  kt::WriteFileAtomically(
      path, kt::testing::BuildRotationC3d(kt::C3dProcessor::kIntel, points, -1.0f, 3, 2, points > 0)
                .bytes);
  return path;
}

void ExpectSameRotations(const kt::C3dRotations& a, const kt::C3dRotations& b) {
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.descriptions, b.descriptions);
  EXPECT_EQ(a.samples_per_frame, b.samples_per_frame);
  EXPECT_EQ(a.rate_hz, b.rate_hz);
  ASSERT_EQ(a.poses.size(), b.poses.size());
  EXPECT_EQ(a.reliability, b.reliability);
  for (std::size_t i = 0; i < a.poses.size(); ++i) {
    if (a.reliability[i] < 0) {
      EXPECT_TRUE(b.poses[i].array().isNaN().all()) << i;
    } else {
      EXPECT_EQ(a.poses[i], b.poses[i]) << i;
    }
  }
}

TEST(C3dRotationsCli, InfoListsTheRotations) {
  TempDir dir;
  const std::string in = WriteRotationFile(dir, "rot.c3d", 0);
  auto r = RunKinetrace("info " + Quote(in));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  // 12 samples, one invalid (reliability −1) and one with a NaN element.
  EXPECT_NE(r.out.find("rotations  2 at 100.000 Hz, 83.3 % of samples valid: PELVIS THIGH"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("points     0 markers x 3 frames"), std::string::npos) << r.out;

  r = RunKinetrace("info --json " + Quote(in));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["rotations"], 2);
  EXPECT_EQ(j["rotation_rate_hz"], 100.0);
  EXPECT_EQ(j["rotation_labels"], (std::vector<std::string>{"PELVIS", "THIGH"}));
  EXPECT_NEAR(j["rotation_valid_fraction"].get<double>(), 10.0 / 12.0, 1e-12);
  EXPECT_EQ(j["points"], 0);

  // A file without rotations says so in JSON and prints no rotations line.
  const std::string plain = SharedData("c3d/c3d_org_sample03/gait-raw.c3d");
  r = RunKinetrace("info --json " + Quote(plain));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_EQ(nlohmann::json::parse(r.out)["rotations"], 0);
  EXPECT_TRUE(nlohmann::json::parse(r.out)["rotation_rate_hz"].is_null());
  r = RunKinetrace("info " + Quote(plain));
  EXPECT_EQ(r.out.find("rotations"), std::string::npos) << r.out;
}

TEST(C3dRotationsCli, ConvertKeepsRotationsC3dToC3d) {
  TempDir dir;
  for (int points : {0, 2}) {
    SCOPED_TRACE("points " + std::to_string(points));
    const std::string in = WriteRotationFile(dir, "in" + std::to_string(points) + ".c3d", points);
    const std::string out = dir.file("out" + std::to_string(points) + ".c3d");
    const auto r = RunKinetrace("convert " + Quote(in) + " " + Quote(out) + " --storage int16");
    ASSERT_EQ(r.exit_code, 0) << r.all;
    EXPECT_NE(r.all.find("2 rotations"), std::string::npos) << r.all;
    const kt::C3dFile a = kt::ReadC3d(in);
    const kt::C3dFile b = kt::ReadC3d(out);
    EXPECT_EQ(b.storage, kt::C3dStorage::kInt16);
    EXPECT_EQ(b.data.num_markers(), static_cast<std::size_t>(points));
    ExpectSameRotations(a.rotations, b.rotations);
    const auto info = RunKinetrace("info " + Quote(out));
    EXPECT_NE(info.out.find("rotations  2 at 100.000 Hz"), std::string::npos) << info.out;
  }
}

TEST(C3dRotationsCli, ConvertUpRotatesPosesWithTheMarkers) {
  TempDir dir;
  const std::string in = WriteRotationFile(dir, "in.c3d", 2);
  const std::string out = dir.file("y_up.c3d");
  const auto r = RunKinetrace("convert -q " + Quote(in) + " " + Quote(out) + " --up y");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const kt::C3dFile a = kt::ReadC3d(in);
  const kt::C3dFile b = kt::ReadC3d(out);
  ASSERT_EQ(a.rotations.poses.size(), b.rotations.poses.size());
  for (std::size_t i = 0; i < a.rotations.poses.size(); ++i) {
    if (a.rotations.reliability[i] < 0) continue;
    // (x, y, z) -> (x, z, −y), for the translation and each axis of the pose.
    const Eigen::Matrix4d& p = a.rotations.poses[i];
    Eigen::Matrix4d want = p;
    want.row(1) = p.row(2);
    want.row(2) = -p.row(1);
    EXPECT_TRUE(b.rotations.poses[i].isApprox(want, 1e-12)) << b.rotations.poses[i];
  }
  // The markers turned the same way.
  EXPECT_NEAR(b.data.position(1, 1).z(), -a.data.position(1, 1).y(), 1e-9);
}

TEST(C3dRotationsCli, ConvertToTrcOrCsvSaysRotationsAreNotCarried) {
  TempDir dir;
  const std::string in = WriteRotationFile(dir, "in.c3d", 2);
  for (const char* ext : {"trc", "csv"}) {
    const std::string out = dir.file(std::string("out.") + ext);
    auto r = RunKinetrace("convert " + Quote(in) + " " + Quote(out));
    ASSERT_EQ(r.exit_code, 0) << r.all;
    EXPECT_NE(r.all.find("warning: the 2 rotations (C3D ROTATION group) of " + in +
                         " are not carried into " + ext + " output"),
              std::string::npos)
        << r.all;
    r = RunKinetrace("convert -q " + Quote(in) + " " + Quote(dir.file(std::string("q.") + ext)));
    ASSERT_EQ(r.exit_code, 0) << r.all;
    EXPECT_EQ(r.all, "");
  }
}

TEST(C3dRotationsCli, CommandsThatNeedMarkersRejectARotationOnlyFile) {
  TempDir dir;
  const std::string in = WriteRotationFile(dir, "rot_only.c3d", 0);
  auto r = RunKinetrace("smooth " + Quote(in) + " " + Quote(dir.file("s.c3d")));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find(in + ": no markers in the file (it holds only 2 rotations)"),
            std::string::npos)
      << r.all;
  EXPECT_FALSE(std::filesystem::exists(dir.file("s.c3d")));
  r = RunKinetrace("fit --model " +
                   Quote(SharedData("opensim/gait2354_synthetic/subject01_simbody.osim")) +
                   " --markers " + Quote(in) + " --out " + Quote(dir.file("x.mot")));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find(in + ": no markers in the file"), std::string::npos) << r.all;
  EXPECT_FALSE(std::filesystem::exists(dir.file("x.mot")));
}

}  // namespace
