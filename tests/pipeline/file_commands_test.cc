// The pipeline's functions for files outside a session (SmoothFile, FitFile, SessionFromFootage,
// CreateParentFolders) in-process, and the session's smoothing names against the smoothing
// library's.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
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
#include "kinetrace/skeleton/model_io.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::Error;

// Expects `f` to throw kt::Error of `kind` whose message contains `text`.
template <typename F>
void ExpectError(F f, Error::Kind kind, const std::string& text) {
  const std::string m = kt::testing::ErrorMessage(f, kind);
  EXPECT_NE(m.find(text), std::string::npos) << m << " (expected '" << text << "')";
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
              Error::Kind::kBadInput, "data row 3 has 0.01 s after 0.02 s");
  EXPECT_FALSE(fs::exists(dir.file("e.csv")));
  back.values(1, 0) = std::numeric_limits<double>::quiet_NaN();
  kt::WriteCsvTable(dir.file("nan.csv"), back);
  ExpectError([&] { kt::pipeline::SmoothFile(dir.file("nan.csv"), dir.file("e.csv"), o); },
              Error::Kind::kBadInput, "data row 2 has no finite time");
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

// A tiny model TOML: a free pelvis with markers P1–P3 and a shank on a knee pin with marker
// "ankle" (or no markers at all).
std::string WriteTinyModel(const kt::testing::TempDir& dir, bool with_markers) {
  std::string text = R"(
[model]
name = "tiny"

[[coordinate]]
name = "rx"
[[coordinate]]
name = "ry"
[[coordinate]]
name = "rz"
[[coordinate]]
name = "tx"
type = "translational"
[[coordinate]]
name = "ty"
type = "translational"
[[coordinate]]
name = "tz"
type = "translational"
[[coordinate]]
name = "knee"

[[segment]]
name = "pelvis"
parent = "ground"
[segment.joint]
name = "ground_pelvis"
type = "free"
coordinates = ["rx", "ry", "rz", "tx", "ty", "tz"]

[[segment]]
name = "shank"
parent = "pelvis"
[segment.joint]
name = "knee_joint"
type = "pin"
coordinates = ["knee"]
parent_offset = { translation = [0, -0.1, 0] }
)";
  if (with_markers) {
    text += R"(
[[marker]]
name = "P1"
segment = "pelvis"
location = [0.1, 0, 0.1]
[[marker]]
name = "P2"
segment = "pelvis"
location = [0.1, 0, -0.1]
[[marker]]
name = "P3"
segment = "pelvis"
location = [-0.1, 0.05, 0]
[[marker]]
name = "ankle"
segment = "shank"
location = [0, -0.4, 0]
)";
  }
  const std::string path = dir.file(with_markers ? "tiny.toml" : "tiny_no_markers.toml");
  std::ofstream(path) << text;
  return path;
}

// `frames` frames at 100 Hz of markers `names` on the tiny model's pelvis (P1–P3 at their
// locations) translated by (0.1·f, 0.9, 0) m, no rotation; other names at the origin.
kt::MarkerTrajectories TinyData(std::size_t frames, const std::vector<std::string>& names) {
  kt::MarkerTrajectories data(frames, names, kt::TimeBase::Constant(100.0));
  for (std::size_t f = 0; f < frames; ++f) {
    const Eigen::Vector3d shift(0.1 * static_cast<double>(f), 0.9, 0.0);
    for (std::size_t i = 0; i < names.size(); ++i) {
      Eigen::Vector3d at = Eigen::Vector3d::Zero();
      if (names[i] == "P1") at = {0.1, 0, 0.1};
      if (names[i] == "P2") at = {0.1, 0, -0.1};
      if (names[i] == "P3") at = {-0.1, 0.05, 0};
      data.SetSample(f, i, at + shift);
    }
  }
  return data;
}

kt::pipeline::FitStageOptions TinyFit(const std::string& model_path,
                                      const kt::MarkerTrajectories* data) {
  kt::pipeline::FitStageOptions o;
  o.model = kt::skeleton::ReadModelFile(model_path);
  o.model_source = model_path;
  o.markers = data;
  o.markers_source = "walk.trc";
  return o;
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

TEST(FitStage, NoModelMarkerMatchingADataLabelIsBadInput) {
  kt::testing::TempDir dir;
  const kt::pipeline::ArtefactLayout layout(dir.path().string());
  // Names that match no model marker: an error naming the marker data and listing labels of
  // both, nothing written.
  const kt::MarkerTrajectories other = TinyData(5, {"LASI", "RASI", "SACR"});
  ExpectError(
      [&] { kt::pipeline::FitStage({}, layout, TinyFit(WriteTinyModel(dir, true), &other)); },
      Error::Kind::kBadInput, "no model marker matches");
  try {
    kt::pipeline::FitStage({}, layout, TinyFit(WriteTinyModel(dir, true), &other));
  } catch (const Error& e) {
    const std::string what = e.what();
    for (const char* text : {"walk.trc", "P1", "ankle", "LASI", "SACR"}) {
      EXPECT_NE(what.find(text), std::string::npos) << text << ": " << what;
    }
  }
  // A model without markers.
  const kt::MarkerTrajectories pelvis = TinyData(5, {"P1", "P2", "P3"});
  ExpectError(
      [&] { kt::pipeline::FitStage({}, layout, TinyFit(WriteTinyModel(dir, false), &pelvis)); },
      Error::Kind::kBadInput, "has no markers");
  EXPECT_FALSE(layout.Exists(kt::pipeline::Artefact::kCoordinates));
  EXPECT_FALSE(layout.Exists(kt::pipeline::Artefact::kFitReport));

  // The reproducer: Gait2354's markers against a C3D of another marker set.
  kt::pipeline::FitFileOptions o;
  o.model = kt::testing::SharedData("opensim/gait2354_synthetic/subject01_simbody.osim");
  o.markers = kt::testing::SharedData("c3d/c3d_org_sample03/gait-raw.c3d");
  o.out = dir.file("x.mot");
  ExpectError([&] { kt::pipeline::FitFile(o); }, Error::Kind::kBadInput, "gait-raw.c3d");
  ExpectError([&] { kt::pipeline::FitFile(o); }, Error::Kind::kBadInput, "no model marker matches");
  EXPECT_FALSE(fs::exists(dir.file("x.mot")));
}

// Only the pelvis markers have data: the knee moves no observed marker and is NaN in the MOT
// (the pelvis pose as constructed), listed in fit.json and the summary.
TEST(FitStage, ACoordinateNoMarkerMovesIsNaN) {
  kt::testing::TempDir dir;
  const kt::pipeline::ArtefactLayout layout(dir.path().string());
  const kt::MarkerTrajectories data = TinyData(8, {"P1", "P2", "P3"});
  const kt::pipeline::FitStageResult r =
      kt::pipeline::FitStage({}, layout, TinyFit(WriteTinyModel(dir, true), &data));
  EXPECT_EQ(r.ik.summary.frames_failed, 0u);
  EXPECT_NE(r.summary.find("1 coordinate no marker moves (NaN)"), std::string::npos) << r.summary;
  const kt::Table mot = kt::ReadMot(layout.Path(kt::pipeline::Artefact::kCoordinates));
  ASSERT_EQ(mot.values.rows(), 8);
  for (Eigen::Index f = 0; f < 8; ++f) {
    EXPECT_TRUE(std::isnan(mot.values(f, Column(mot, "knee")))) << f;
    EXPECT_NEAR(mot.values(f, Column(mot, "tx")), 0.1 * static_cast<double>(f), 1e-6);
    EXPECT_NEAR(mot.values(f, Column(mot, "ty")), 0.9, 1e-6);
    EXPECT_NEAR(mot.values(f, Column(mot, "rz")), 0.0, 1e-4);  // degrees
  }
  const nlohmann::json j = ReadJson(layout.Path(kt::pipeline::Artefact::kFitReport));
  EXPECT_EQ(j["unobserved_coordinates"], nlohmann::json::array({"knee"}));
  EXPECT_EQ(j["verdict"]["ok"], true);
}

// Most or all frames failing: the summary and fit.json say the fit failed; an undefined marker
// RMS is "-" in the summary and null in fit.json, never 0.
TEST(FitStage, AFailedFitSaysSoAndUndefinedErrorsStayUndefined) {
  kt::testing::TempDir dir;
  const kt::pipeline::ArtefactLayout layout(dir.path().string());
  const std::string model = WriteTinyModel(dir, true);
  kt::MarkerTrajectories none = TinyData(10, {"P1", "P2", "P3"});
  for (std::size_t f = 0; f < 10; ++f) {
    for (std::size_t i = 0; i < 3; ++i) none.SetMissing(f, i);
  }
  kt::pipeline::FitStageResult r = kt::pipeline::FitStage({}, layout, TinyFit(model, &none));
  EXPECT_EQ(r.ik.summary.frames_failed, 10u);
  EXPECT_NE(r.summary.find("marker RMS -"), std::string::npos) << r.summary;
  EXPECT_EQ(r.summary.find("0.00 mm"), std::string::npos) << r.summary;
  EXPECT_NE(r.summary.find("the fit failed: every frame failed (10)"), std::string::npos)
      << r.summary;
  nlohmann::json j = ReadJson(layout.Path(kt::pipeline::Artefact::kFitReport));
  EXPECT_TRUE(j["marker_rms_mean_m"].is_null()) << j["marker_rms_mean_m"];
  EXPECT_TRUE(j["marker_max_m"].is_null()) << j["marker_max_m"];
  EXPECT_EQ(j["verdict"]["ok"], false);
  EXPECT_EQ(j["verdict"]["reasons"], nlohmann::json::array({"every frame failed (10)"}));

  // 6 of 10 frames without data: failed; 5 of 10: not.
  kt::MarkerTrajectories most = TinyData(10, {"P1", "P2", "P3"});
  for (std::size_t f = 0; f < 6; ++f) {
    most.SetMissing(f, 0);
    most.SetMissing(f, 1);
  }
  r = kt::pipeline::FitStage({}, layout, TinyFit(model, &most));
  EXPECT_NE(r.summary.find("the fit failed: 6 of 10 frames failed (more than half)"),
            std::string::npos)
      << r.summary;
  EXPECT_NE(r.summary.find(" mm"), std::string::npos) << r.summary;  // 4 frames solved
  j = ReadJson(layout.Path(kt::pipeline::Artefact::kFitReport));
  EXPECT_EQ(j["verdict"]["ok"], false);
  EXPECT_TRUE(j["marker_rms_mean_m"].is_number());
  kt::MarkerTrajectories half = TinyData(10, {"P1", "P2", "P3"});
  for (std::size_t f = 0; f < 5; ++f) {
    half.SetMissing(f, 0);
    half.SetMissing(f, 1);
  }
  r = kt::pipeline::FitStage({}, layout, TinyFit(model, &half));
  EXPECT_EQ(r.summary.find("failed:"), std::string::npos) << r.summary;
  EXPECT_EQ(ReadJson(layout.Path(kt::pipeline::Artefact::kFitReport))["verdict"]["ok"], true);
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
  kt::CreateParentFolders({dir.file("a/b/c.c3d"), "", dir.file("d.json")});
  EXPECT_TRUE(fs::is_directory(dir.file("a/b")));
  std::ofstream(dir.file("file")) << "x";
  ExpectError([&] { kt::CreateParentFolders({dir.file("file/sub/x.csv")}); }, Error::Kind::kIo,
              "cannot create the folder");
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
