// End-to-end tests of `kinetrace fit` on OpenSim's Gait2354 IK test data.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_support.h"
#include "kinetrace/core/io/marker_file.h"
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
    if (name.starts_with("mtp_angle")) {
      // No marker of subject01's set is on the toes: the mtp angles are undetermined, NaN
      // (OpenSim writes their default).
      for (std::size_t i = 0; i < got.num_rows(); ++i) {
        EXPECT_TRUE(std::isnan(got.values(i, g))) << name << " row " << i;
      }
      ++compared;
      continue;
    }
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

// The Gait2354 synthetic markers with `edit` applied, written as a TRC in `dir`.
template <typename Edit>
std::string EditedGaitMarkers(const TempDir& dir, const std::string& name, Edit edit) {
  kt::MarkerTrajectories data =
      kt::ReadMarkerFile(
          SharedData("opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc"))
          .data;
  edit(&data);
  const std::string path = dir.file(name);
  kt::WriteMarkerFile(path, data);
  return path;
}

// Issue "Trust" 1: a model none of whose markers matches a data label (or one without markers)
// is bad input naming the marker file, not an all-zero pose reported as solved.
TEST(FitCli, NoModelMarkerMatchingADataLabelIsBadInput) {
  TempDir dir;
  const std::string model = SharedData("opensim/gait2354_synthetic/subject01_simbody.osim");
  const std::string c3d = SharedData("c3d/c3d_org_sample03/gait-raw.c3d");
  const std::string out = dir.file("x.mot");
  auto r = RunKinetrace("fit --model " + Quote(model) + " --markers " + Quote(c3d) + " --out " +
                        Quote(out));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("gait-raw.c3d"), std::string::npos) << r.all;
  EXPECT_NE(r.all.find("no model marker matches"), std::string::npos) << r.all;
  EXPECT_NE(r.all.find("R.ASIS"), std::string::npos) << r.all;  // a model marker
  EXPECT_FALSE(std::filesystem::exists(out));
  // A model without markers.
  const std::string empty = dir.file("empty.toml");
  std::ofstream(empty) << "[model]\nname = \"empty\"\n\n[[coordinate]]\nname = \"hip\"\n\n"
                          "[[segment]]\nname = \"thigh\"\nparent = \"ground\"\n"
                          "[segment.joint]\ntype = \"pin\"\ncoordinates = [\"hip\"]\n";
  r = RunKinetrace(
      "fit --model " + Quote(empty) + " --markers " +
      Quote(SharedData("opensim/gait2354_synthetic/subject01_synthetic_marker_data.trc")) +
      " --out " + Quote(out));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("has no markers"), std::string::npos) << r.all;
  EXPECT_FALSE(std::filesystem::exists(out));
}

// Issue "Trust" 2: with only the three pelvis markers, the pelvis is solved and every
// coordinate no marker moves is NaN in the MOT, not 0.
TEST(FitCli, CoordinatesNoMarkerMovesAreNaN) {
  TempDir dir;
  const std::string trc = EditedGaitMarkers(dir, "pelvis.trc", [](kt::MarkerTrajectories* d) {
    for (std::size_t i = 0; i < d->num_markers(); ++i) {
      const std::string name = d->marker_names()[i];
      if (name != "R.ASIS" && name != "L.ASIS" && name != "V.Sacral") {
        d->set_marker_name(i, "X." + name);
      }
    }
  });
  const std::string out = dir.file("pelvis.mot");
  const std::string report = dir.file("fit.json");
  const auto r = RunKinetrace(
      "fit --model " + Quote(SharedData("opensim/gait2354_synthetic/subject01_simbody.osim")) +
      " --markers " + Quote(trc) + " --out " + Quote(out) + " --report " + Quote(report));
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.all.find("written as NaN"), std::string::npos) << r.all;
  const kt::Table mot = kt::ReadMot(out);
  const kt::Table want =
      kt::ReadMot(SharedData("opensim/gait2354_synthetic/std_subject01_walk1_ik.mot"));
  ASSERT_EQ(mot.num_rows(), 73u);
  for (const char* name : {"hip_flexion_r", "knee_angle_r", "ankle_angle_l", "lumbar_extension"}) {
    for (std::size_t i = 0; i < mot.num_rows(); ++i) {
      EXPECT_TRUE(std::isnan(mot.values(i, mot.column(name)))) << name << " row " << i;
    }
  }
  // The pelvis position is OpenSim's (its orientation from 3 markers is too, to a few degrees:
  // OpenSim's solution fits all 31 markers).
  for (std::size_t i = 0; i < mot.num_rows(); ++i) {
    EXPECT_NEAR(mot.values(i, mot.column("pelvis_tx")), want.values(i, want.column("pelvis_tx")),
                0.02);
  }
  std::ifstream in(report);
  const nlohmann::json j = nlohmann::json::parse(in);
  const auto& unobserved = j["unobserved_coordinates"];
  EXPECT_NE(std::find(unobserved.begin(), unobserved.end(), "knee_angle_r"), unobserved.end());
  EXPECT_EQ(std::find(unobserved.begin(), unobserved.end(), "pelvis_tx"), unobserved.end());
}

// More than half of the frames failing is a failed fit: exit code 1, the outputs written.
TEST(FitCli, MostFramesFailingIsAFailedFit) {
  TempDir dir;
  const std::string model = SharedData("opensim/gait2354_synthetic/subject01_simbody.osim");
  auto blank = [](std::size_t frames) {
    return [frames](kt::MarkerTrajectories* d) {
      for (std::size_t f = 0; f < frames; ++f) {
        for (std::size_t i = 0; i < d->num_markers(); ++i) d->SetMissing(f, i);
      }
    };
  };
  const std::string out = dir.file("most.mot");
  auto r = RunKinetrace("fit --model " + Quote(model) + " --markers " +
                        Quote(EditedGaitMarkers(dir, "most.trc", blank(40))) + " --out " +
                        Quote(out) + " --report " + Quote(dir.file("most.json")) + " --threads 2");
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_NE(r.all.find("the fit failed: 40 of 73 frames failed"), std::string::npos) << r.all;
  EXPECT_TRUE(std::filesystem::exists(out));
  std::ifstream in(dir.file("most.json"));
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["verdict"]["ok"], false);
  // Every frame: the undefined errors are "-", not 0.
  r = RunKinetrace("fit --model " + Quote(model) + " --markers " +
                   Quote(EditedGaitMarkers(dir, "all.trc", blank(73))) + " --out " +
                   Quote(dir.file("all.mot")) + " --threads 2");
  EXPECT_EQ(r.exit_code, 1) << r.all;
  EXPECT_NE(r.all.find("marker RMS mean -, max -"), std::string::npos) << r.all;
  // At most half: not a failed fit.
  r = RunKinetrace("fit --model " + Quote(model) + " --markers " +
                   Quote(EditedGaitMarkers(dir, "some.trc", blank(36))) + " --out " +
                   Quote(dir.file("some.mot")) + " --threads 2 -q");
  EXPECT_EQ(r.exit_code, 0) << r.all;
}

// Ceres logs through glog: a frame whose fit fails on a huge coordinate (1e300 m) gets Ceres's
// message on stderr, but never glog's "Logging before InitGoogleLogging()" preamble.
TEST(FitCli, CeresMessagesComeWithoutGlogsPreamble) {
  TempDir dir;
  const std::string trc = EditedGaitMarkers(dir, "huge.trc", [](kt::MarkerTrajectories* d) {
    d->SetSample(3, 0, Eigen::Vector3d(1e300, 1.0, 0.0));
  });
  const auto r = RunKinetrace(
      "fit --model " + Quote(SharedData("opensim/gait2354_synthetic/subject01_simbody.osim")) +
      " --markers " + Quote(trc) + " --out " + Quote(dir.file("h.mot")) + " --threads 2");
  EXPECT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.all.find("1 failed"), std::string::npos) << r.all;  // Ceres did run and fail
  EXPECT_EQ(r.all.find("InitGoogleLogging"), std::string::npos) << r.all;
  EXPECT_EQ(r.all.find("WARNING: Logging before"), std::string::npos) << r.all;
  EXPECT_EQ(r.all.find("Terminating:"), std::string::npos) << r.all;  // Ceres's own ERROR line
}

}  // namespace
