// The pipeline's functions for files outside a session (SmoothFile, FitFile, SessionFromFootage,
// CreateParentFolders) in-process, and the session's smoothing names against the smoothing
// library's.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/rig.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/fit_file.h"
#include "kinetrace/pipeline/footage_session.h"
#include "kinetrace/pipeline/smooth_file.h"
#include "kinetrace/pipeline/stages.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::Error;

// Expects `f` to throw kt::Error of `kind` whose message contains `text`.
template <typename F>
void ExpectError(F f, Error::Kind kind, const std::string& text) {
  try {
    f();
    ADD_FAILURE() << "no error; expected one containing '" << text << "'";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

// A signal table t, y = 3t² − t + 0.5, w = 1 at 100 Hz over 1 s.
std::string WriteQuadraticTable(const kt::testing::TempDir& dir) {
  kt::Table t;
  t.column_labels = {"t", "y", "w"};
  t.values.resize(101, 3);
  for (int i = 0; i <= 100; ++i) {
    const double s = 0.01 * i;
    t.values(i, 0) = s;
    t.values(i, 1) = 3.0 * s * s - s + 0.5;
    t.values(i, 2) = 1.0;
  }
  const std::string path = dir.file("signals.csv");
  kt::WriteCsvTable(path, t);
  return path;
}

int Column(const kt::Table& t, const std::string& label) {
  for (std::size_t c = 0; c < t.column_labels.size(); ++c) {
    if (t.column_labels[c] == label) return static_cast<int>(c);
  }
  ADD_FAILURE() << "no column " << label;
  return 0;
}

TEST(SmoothFile, QuinticSplineReproducesAQuadraticAndItsDerivatives) {
  // A smoothing spline penalising the 3rd derivative leaves polynomials of degree < 3
  // unpenalised: the quadratic comes back exactly, whatever the smoothing parameter.
  kt::testing::TempDir dir;
  const std::string in = WriteQuadraticTable(dir);
  kt::pipeline::SmoothFileOptions o;
  o.series.method = kt::smoothing::Method::kSpline;
  o.series.spline.m = 3;
  o.series.spline.mode = kt::smoothing::SplineMode::kGivenCutoff;
  o.series.spline.value = 4.0;
  o.series.derivatives = 2;
  o.weights_column = "w";
  o.report = dir.file("report.json");
  const kt::pipeline::SmoothFileResult r = kt::pipeline::SmoothFile(in, dir.file("out.csv"), o);
  EXPECT_EQ(r.signals, 1u);  // the weights column is not a signal
  EXPECT_FALSE(r.weights_ignored);
  const kt::Table out = kt::ReadCsvTable(dir.file("out.csv"));
  ASSERT_EQ(out.column_labels.size(), 4u);  // t, y, y_d1, y_d2
  const int y = Column(out, "y"), d1 = Column(out, "y_d1"), d2 = Column(out, "y_d2");
  for (Eigen::Index i = 0; i < out.values.rows(); ++i) {
    const double s = out.values(i, 0);
    EXPECT_NEAR(out.values(i, y), 3.0 * s * s - s + 0.5, 1e-8) << "t = " << s;
    EXPECT_NEAR(out.values(i, d1), 6.0 * s - 1.0, 1e-6) << "t = " << s;
    EXPECT_NEAR(out.values(i, d2), 6.0, 1e-4) << "t = " << s;
  }
  std::ifstream report(dir.file("report.json"));
  const std::string text((std::istreambuf_iterator<char>(report)), {});
  EXPECT_NE(text.find("\"signals\""), std::string::npos);
  EXPECT_NE(text.find("\"method\": \"spline\""), std::string::npos);
}

TEST(SmoothFile, FiltersIgnoreWeightsAndBadTablesAreErrors) {
  kt::testing::TempDir dir;
  const std::string in = WriteQuadraticTable(dir);
  kt::pipeline::SmoothFileOptions o;
  o.series.method = kt::smoothing::Method::kButterworth;
  o.series.cutoff_hz = 10.0;
  o.weights_column = "w";
  EXPECT_TRUE(kt::pipeline::SmoothFile(in, dir.file("b.csv"), o).weights_ignored);

  ExpectError([&] { kt::pipeline::SmoothFile(in, dir.file("b.trc"), o); }, Error::Kind::kUsage,
              "only be written as CSV");
  o.weights_column = "nope";
  ExpectError([&] { kt::pipeline::SmoothFile(in, dir.file("c.csv"), o); }, Error::Kind::kUsage,
              "no column 'nope'");
  EXPECT_FALSE(fs::exists(dir.file("c.csv")));
  o.weights_column.clear();
  o.derivatives_out = dir.file("d.txt");
  ExpectError([&] { kt::pipeline::SmoothFile(in, dir.file("c.csv"), o); }, Error::Kind::kUsage,
              ".csv");
  o.derivatives_out.clear();

  kt::Table back;
  back.column_labels = {"t", "y"};
  back.values.resize(3, 2);
  back.values << 0.0, 1.0, 0.02, 2.0, 0.01, 3.0;
  kt::WriteCsvTable(dir.file("back.csv"), back);
  ExpectError([&] { kt::pipeline::SmoothFile(dir.file("back.csv"), dir.file("e.csv"), o); },
              Error::Kind::kBadInput, "strictly increasing");
  EXPECT_FALSE(fs::exists(dir.file("e.csv")));
}

TEST(FitFile, ResolvesTheSetupAndRejectsBadRequests) {
  kt::testing::TempDir dir;
  const std::string g = kt::testing::SharedData("opensim/gait2354_synthetic/");
  kt::pipeline::FitFileOptions o;
  ExpectError([&] { kt::pipeline::FitFile(o); }, Error::Kind::kUsage, "no model");
  o.model = g + "subject01_simbody.osim";
  ExpectError([&] { kt::pipeline::FitFile(o); }, Error::Kind::kUsage, "no marker data");
  o.markers = g + "subject01_synthetic_marker_data.trc";
  o.out = dir.file("ik.txt");
  ExpectError([&] { kt::pipeline::FitFile(o); }, Error::Kind::kUsage, ".mot or .sto");
  o.out = dir.file("ik.mot");
  o.time_range = std::make_pair(0.8, 0.6);
  ExpectError([&] { kt::pipeline::FitFile(o); }, Error::Kind::kUsage, "A ≤ B");

  // With the setup: its tasks and time range, overridden by an explicit one; the marker
  // errors go beside the output by default.
  o.setup = g + "subject01_Setup_InverseKinematics.xml";
  o.time_range = std::make_pair(0.5, 0.6);
  const kt::pipeline::FitFileResult r = kt::pipeline::FitFile(o);
  const kt::Table mot = kt::ReadMot(dir.file("ik.mot"));
  ASSERT_GT(mot.values.rows(), 0);
  EXPECT_EQ(static_cast<std::size_t>(mot.values.rows()), r.fit.ik.summary.frames);
  EXPECT_EQ(r.fit.ik.summary.frames_failed, 0u);
  EXPECT_GE(mot.values(0, 0), 0.5 - 1e-9);
  EXPECT_LE(mot.values(mot.values.rows() - 1, 0), 0.6 + 1e-9);
  EXPECT_TRUE(fs::exists(dir.file("ik_marker_errors.sto")));
  EXPECT_LT(r.fit.ik.summary.marker_rms_mean_m, 0.005);  // synthetic markers: a near-exact fit
}

TEST(FootageSession, OneCameraPerFootageInRigOrder) {
  kt::testing::TempDir dir;
  std::ofstream(dir.file("map.toml")) << "[markers]\nfamily = \"tag36h11\"\ntag_size = 0.08\n"
                                         "tags = [{ id = 3, segment = \"pelvis\" }]\n";
  kt::Rig rig;
  for (const char* name : {"left", "right"}) {
    rig.Add(kt::Camera(name, 640, 480, 500.0, 500.0, 320.0, 240.0, 0.0,
                       kt::DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0, 0.0}));
  }
  const kt::Session s = kt::pipeline::SessionFromFootage(rig, "c.toml", {"a.mkv", "b.mkv"},
                                                         dir.file("map.toml"), 50.0);
  ASSERT_EQ(s.cameras.size(), 2u);
  EXPECT_EQ(s.cameras[0].name, "left");
  EXPECT_EQ(s.cameras[1].trial, "b.mkv");
  EXPECT_EQ(s.fps, 50.0);
  EXPECT_TRUE(s.path.empty());
  ExpectError(
      [&] {
        kt::pipeline::SessionFromFootage(rig, "c.toml", {"a.mkv"}, dir.file("map.toml"), 50.0);
      },
      Error::Kind::kUsage, "'c.toml' has 2");
}

TEST(CreateParentFolders, CreatesNestedFoldersAndNamesTheOneItCannot) {
  kt::testing::TempDir dir;
  kt::pipeline::CreateParentFolders({dir.file("a/b/c.c3d"), "", dir.file("d.json")});
  EXPECT_TRUE(fs::is_directory(dir.file("a/b")));
  std::ofstream(dir.file("file")) << "x";
  ExpectError([&] { kt::pipeline::CreateParentFolders({dir.file("file/sub/x.csv")}); },
              Error::Kind::kIo, "cannot create the folder");
}

TEST(SessionSmoothing, EverySessionMethodAndModeIsTheSmoothingLibrarys) {
  const std::string kMinimal =
      "[session]\nfps = 60.0\n[[camera]]\nname = \"c\"\ntrial = \"c.mkv\"\n[markers]\n"
      "tag_size = 0.05\ntags = [{ id = 1, segment = \"pelvis\" }]\n";
  // The session reader (core, below the smoothing library) keeps its own list of names; every
  // name the library offers must parse and map to the same enum, and an unknown one must not.
  for (const std::string& method : kt::smoothing::MethodNames()) {
    const kt::Session s =
        kt::ParseSessionToml(kMinimal + "[smoothing]\nmethod = \"" + method + "\"\n", "s.toml");
    EXPECT_EQ(kt::pipeline::SessionSmoothingOptions(s).method,
              kt::smoothing::MethodFromString(method));
  }
  for (const std::string& mode : kt::smoothing::SplineModeOptionNames()) {
    const kt::Session s =
        kt::ParseSessionToml(kMinimal + "[smoothing]\nmode = \"" + mode + "\"\n", "s.toml");
    EXPECT_EQ(kt::pipeline::SessionSmoothingOptions(s).spline.mode,
              kt::smoothing::SplineModeFromString(mode));
  }
  EXPECT_THROW(kt::ParseSessionToml(kMinimal + "[smoothing]\nmethod = \"loess\"\n", "s.toml"),
               Error);
}

}  // namespace
