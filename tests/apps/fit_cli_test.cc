// End-to-end tests of `kinetrace fit` on OpenSim's Gait2354 IK test data.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_support.h"
#include "kinetrace/core/io/mot.h"
#include "test_support.h"

namespace {

using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::SharedData;
using kt::testing::TempDir;

TEST(FitCli, RecoversOpenSimsSolutionFromTheSetup) {
  TempDir dir;
  const std::string setup =
      SharedData("opensim/gait2354_synthetic/subject01_Setup_InverseKinematics.xml");
  const std::string out = dir.file("walk_ik.mot");
  const std::string report = dir.file("r.json");
  const auto r = RunKinetrace("fit --setup " + Quote(setup) + " --out " + Quote(out) +
                              " --report " + Quote(report) + " --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const kt::Table got = kt::ReadMot(out);
  const kt::Table want =
      kt::ReadMot(SharedData("opensim/gait2354_synthetic/std_subject01_walk1_ik.mot"));
  ASSERT_EQ(got.num_rows(), want.num_rows());
  int compared = 0;
  for (std::size_t c = 1; c < want.num_columns(); ++c) {
    const std::string& name = want.column_labels[c];
    const std::size_t g = got.column(name);
    double ss = 0.0;
    for (std::size_t i = 0; i < want.num_rows(); ++i) {
      const double d = got.values(i, g) - want.values(i, c);
      ss += d * d;
    }
    const double rms = std::sqrt(ss / want.num_rows());
    const bool translation = name == "pelvis_tx" || name == "pelvis_ty" || name == "pelvis_tz";
    EXPECT_LT(rms, translation ? 0.0005 : 0.05) << name;  // m / degrees
    ++compared;
  }
  EXPECT_EQ(compared, 23);
  std::ifstream in(report);
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* key :
       {"frames", "frames_failed", "marker_rms_mean_m", "marker_max_m", "coordinates", "seconds"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["frames"], 73);
  EXPECT_EQ(j["frames_failed"], 0);
  EXPECT_LT(j["marker_rms_mean_m"].get<double>(), 1e-4);
  EXPECT_EQ(j["coordinates"].size(), 23u);
  // The marker-error table beside --out, OpenSim's columns.
  const kt::Table e = kt::ReadMot(dir.file("walk_ik_marker_errors.sto"));
  EXPECT_TRUE(e.FindColumn("total_squared_error").has_value());
  EXPECT_TRUE(e.FindColumn("marker_error_RMS").has_value());
  EXPECT_TRUE(e.FindColumn("marker_error_max").has_value());
}

TEST(FitCli, BadInputsFailCleanly) {
  TempDir dir;
  const std::string model = SharedData("opensim/gait2354_synthetic/subject01_simbody.osim");
  const std::string out = dir.file("x.mot");
  // Missing marker file: I/O error naming it, nothing written.
  auto r = RunKinetrace("fit --model " + Quote(model) + " --markers " + Quote(dir.file("no.trc")) +
                        " --out " + Quote(out));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.all.find("no.trc"), std::string::npos) << r.all;
  EXPECT_FALSE(std::filesystem::exists(out));
  // A malformed model: bad input (3), naming the file.
  const std::string bad = dir.file("bad.osim");
  std::ofstream(bad) << "<OpenSimDocument Version=\"40000\"><Model><BodySet>";
  r = RunKinetrace(
      "fit --model " + Quote(bad) + " --markers " +
      Quote(SharedData("opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc")) +
      " --out " + Quote(out));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("bad.osim"), std::string::npos) << r.all;
  EXPECT_FALSE(std::filesystem::exists(out));
  // No model at all: usage error.
  r = RunKinetrace("fit --markers x.trc");
  EXPECT_EQ(r.exit_code, 2) << r.all;
}

}  // namespace
