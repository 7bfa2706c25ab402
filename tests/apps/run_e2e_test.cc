// End to end: `kinetrace run` on a small rendered synthetic session (2 s, 3 cameras, 640×480),
// scored against the exact ground truth; and the same session with a rotated camera in the
// claimed calibration: systematic, the right camera named, and after the fix within bounds.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>
#include <vector>

#include "cli_support.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::TempDir;

// The synthetic lab of the end-to-end tests: 3 cameras over a 120° arc from beside to ahead
// of the subject walking in place (front and right side seen by two cameras), 640×480, 2 s at
// 60 fps.
const char* kSynthArgs =
    " --cameras 3 --resolution 640x480 --seconds 2 --volume 1.2x1.2 --walk-speed 0 "
    "--tag-size 0.08 --fov 50 --camera-distance 1.0 --camera-arc 120 --camera-arc-centre 60 "
    "--no-bodies --calibration-seconds 1 --quiet";

// The bounds: landmark RMSE 1 mm, joint angles 0.5° (measured: 0.09° clean, 0.10°
// after re-orienting the rotated camera).
constexpr double kLandmarkBoundM = 0.001;
constexpr double kJointAngleBoundDeg = 0.5;

// Writes a copy of the session with the given [diagnose] settings.
std::string SessionWith(const std::string& session, bool fix, bool continue_on_systematic,
                        const std::string& name) {
  kt::Session s = kt::ReadSessionToml(session + "/session.toml");
  s.diagnose_fix = fix;
  s.continue_on_systematic = continue_on_systematic;
  const std::string path = session + "/" + name;
  kt::WriteSessionToml(s, path);
  return path;
}

struct Scores {
  double landmark_rmse_m = NAN;  // 3-D, triangulated samples
  long landmark_samples = 0;
  double joint_angle_rmse_deg = NAN;  // rotational coordinates, frames and coordinates solved
  long angle_samples = 0;
};

Scores Score(const std::string& session, const std::string& run, const std::string& landmarks) {
  Scores s;
  const kt::MarkerTrajectories truth = kt::ReadMarkerFile(session + "/truth/landmarks.c3d").data;
  const kt::MarkerTrajectories got = kt::ReadMarkerFile(run + "/" + landmarks).data;
  double sum = 0.0;
  for (std::size_t m = 0; m < got.num_markers(); ++m) {
    const auto t = truth.FindMarker(got.marker_names()[m]);
    if (!t) continue;
    for (std::size_t f = 0; f < got.num_frames() && f < truth.num_frames(); ++f) {
      if (!got.valid(f, m)) continue;
      sum += (got.position(f, m) - truth.position(f, *t)).squaredNorm();
      ++s.landmark_samples;
    }
  }
  if (s.landmark_samples > 0) s.landmark_rmse_m = std::sqrt(sum / s.landmark_samples);
  if (!fs::exists(run + "/coordinates.mot")) return s;
  const kt::Table tm = kt::ReadMot(session + "/truth/coordinates.mot");
  const kt::Table gm = kt::ReadMot(run + "/coordinates.mot");
  const kt::skeleton::Model model = kt::skeleton::BuiltinLowerBodyModel();
  double asum = 0.0;
  for (const auto& c : model.coordinates) {
    if (c.type != kt::skeleton::Coordinate::Type::kRotational) continue;
    const auto ti = tm.FindColumn(c.name), gi = gm.FindColumn(c.name);
    if (!ti || !gi) continue;
    for (Eigen::Index r = 0; r < gm.values.rows() && r < tm.values.rows(); ++r) {
      const double d = gm.values(r, static_cast<Eigen::Index>(*gi)) -
                       tm.values(r, static_cast<Eigen::Index>(*ti));
      if (!std::isfinite(d)) continue;
      asum += d * d;
      ++s.angle_samples;
    }
  }
  if (s.angle_samples > 0) s.joint_angle_rmse_deg = std::sqrt(asum / s.angle_samples);
  return s;
}

nlohmann::json ReadJson(const std::string& path) {
  return nlohmann::json::parse(kt::ReadFileToString(path));
}

// A folder for `run --from fit`: session.toml with a tiny model (a free pelvis with markers
// P1–P3) and out/landmarks_smoothed.c3d holding `labels` over 10 frames at 100 Hz, missing in
// the first `missing` frames.
std::string FitOnlySession(const TempDir& dir, const std::vector<std::string>& labels,
                           std::size_t missing) {
  std::ofstream(dir.file("session.toml"))
      << "[session]\nname = \"fit_only\"\nfps = 100.0\n\n"
         "[[camera]]\nname = \"cam_0\"\ntrial = \"cam_0.mkv\"\n\n"
         "[model]\nfile = \"tiny.toml\"\n";
  std::ofstream(dir.file("tiny.toml"))
      << "[model]\nname = \"tiny\"\n\n"
         "[[coordinate]]\nname = \"rx\"\n[[coordinate]]\nname = \"ry\"\n"
         "[[coordinate]]\nname = \"rz\"\n"
         "[[coordinate]]\nname = \"tx\"\ntype = \"translational\"\n"
         "[[coordinate]]\nname = \"ty\"\ntype = \"translational\"\n"
         "[[coordinate]]\nname = \"tz\"\ntype = \"translational\"\n\n"
         "[[segment]]\nname = \"pelvis\"\nparent = \"ground\"\n[segment.joint]\n"
         "type = \"free\"\ncoordinates = [\"rx\", \"ry\", \"rz\", \"tx\", \"ty\", \"tz\"]\n\n"
         "[[marker]]\nname = \"P1\"\nsegment = \"pelvis\"\nlocation = [0.1, 0, 0.1]\n"
         "[[marker]]\nname = \"P2\"\nsegment = \"pelvis\"\nlocation = [0.1, 0, -0.1]\n"
         "[[marker]]\nname = \"P3\"\nsegment = \"pelvis\"\nlocation = [-0.1, 0.05, 0]\n";
  const std::vector<Eigen::Vector3d> at = {{0.1, 0, 0.1}, {0.1, 0, -0.1}, {-0.1, 0.05, 0}};
  kt::MarkerTrajectories data(10, labels, kt::TimeBase::Constant(100.0));
  for (std::size_t f = 0; f < 10; ++f) {
    for (std::size_t i = 0; i < labels.size(); ++i) {
      if (f < missing) {
        data.SetMissing(f, i);
      } else {
        data.SetSample(f, i, at[i % 3] + Eigen::Vector3d(0.01 * static_cast<double>(f), 0.9, 0));
      }
    }
  }
  fs::create_directories(dir.file("out"));
  kt::WriteMarkerFile(dir.file("out/landmarks_smoothed.c3d"), data);
  return "run " + Quote(dir.file("session.toml")) + " --out " + Quote(dir.file("out")) +
         " --from fit --threads 1";
}

// `run --from fit` in a folder that no run wrote (only a landmarks file put there by hand) is
// refused before the fit: the fit's failures through `run` are tested in-process
// (tests/pipeline) and through `fit` (fit_cli_test.cc).
TEST(RunFit, ResumingAFolderNoRunWroteIsRefused) {
  TempDir dir;
  const auto r = RunKinetrace(FitOnlySession(dir, {"P1", "P2", "P3"}, 0));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("no earlier run in this folder to resume from fit"), std::string::npos)
      << r.all;
  EXPECT_FALSE(fs::exists(dir.file("out/coordinates.mot")));
  EXPECT_TRUE(fs::exists(dir.file("out/landmarks_smoothed.c3d")));
}

// A folder is read as the session.toml it holds; one without is a usage error naming it, and
// nothing is written.
TEST(RunSession, AFolderWithoutASessionFileIsNamed) {
  TempDir dir;
  fs::create_directories(dir.file("empty"));
  for (const std::string& args :
       {"run " + Quote(dir.file("empty")) + " --out " + Quote(dir.file("out")),
        "calibrate --session " + Quote(dir.file("empty")) + " --out " + Quote(dir.file("out"))}) {
    const auto r = RunKinetrace(args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.all;
    EXPECT_NE(r.all.find("empty' is a folder without a session.toml"), std::string::npos) << r.all;
    EXPECT_FALSE(fs::exists(dir.file("out"))) << args;
  }
}

TEST(RunEndToEnd, CleanSessionHasNoFaultyCameraAndIsWithinTheErrorBounds) {
  TempDir dir;
  const std::string session = dir.file("s");
  auto r = RunKinetrace("synth --out " + Quote(session) + kSynthArgs);
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const std::string run = dir.file("run");
  r = RunKinetrace("run " + Quote(SessionWith(session, false, true, "session_continue.toml")) +
                   " --out " + Quote(run) + " --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  for (const char* f : {"calibration.toml", "landmarks_raw.c3d", "residuals.csv", "diagnosis.json",
                        "landmarks_smoothed.c3d", "landmarks_smoothed.trc", "derivatives.csv",
                        "coordinates.mot", "marker_errors.sto", "report.html", "run.json"}) {
    EXPECT_TRUE(fs::exists(fs::path(run) / f)) << f;
  }
  const nlohmann::json diag = ReadJson(run + "/diagnosis.json");
  EXPECT_EQ(diag["overall"], "random") << diag["findings"].dump();
  for (const auto& c : diag["cameras"]) EXPECT_EQ(c["verdict"], "random") << c.dump();
  const Scores s = Score(session, run, "landmarks_smoothed.c3d");
  ASSERT_GT(s.landmark_samples, 1000);
  EXPECT_LE(s.landmark_rmse_m, kLandmarkBoundM);
  ASSERT_GT(s.angle_samples, 500);
  EXPECT_LE(s.joint_angle_rmse_deg, kJointAngleBoundDeg);
  std::printf(
      "end to end (clean): landmarks %.3f mm over %ld samples, joint angles %.3f deg over %ld\n",
      1000.0 * s.landmark_rmse_m, s.landmark_samples, s.joint_angle_rmse_deg, s.angle_samples);
  // Resuming from a later stage reproduces that stage's artefacts.
  const std::string mot = kt::ReadFileToString(run + "/coordinates.mot");
  r = RunKinetrace("run " + Quote(session + "/session_continue.toml") + " --out " + Quote(run) +
                   " --from smooth --to fit --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  EXPECT_EQ(kt::ReadFileToString(run + "/coordinates.mot"), mot);
}

TEST(RunEndToEnd, RotatedCameraIsSystematicNamedAndFixed) {
  TempDir dir;
  const std::string session = dir.file("s");
  auto r = RunKinetrace("synth --out " + Quote(session) + kSynthArgs +
                        " --fault camera=2,rotate_deg=0.3");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  // The lab's (claimed) calibration has the fault; the run uses it as given (the session named
  // by its folder).
  const std::string run = dir.file("run");
  r = RunKinetrace("run " + Quote(session) + " --out " + Quote(run) + " --threads 2 --quiet");
  EXPECT_EQ(r.exit_code, 4) << r.all;
  const nlohmann::json diag = ReadJson(run + "/diagnosis.json");
  EXPECT_EQ(diag["overall"], "systematic");
  for (const auto& c : diag["cameras"]) {
    EXPECT_EQ(c["verdict"] == "systematic", c["name"] == "cam_2") << c.dump();
  }
  EXPECT_FALSE(fs::exists(run + "/coordinates.mot"));  // stopped before smoothing
  EXPECT_TRUE(ReadJson(run + "/run.json")["stopped"].get<bool>());
  EXPECT_TRUE(fs::exists(run + "/report.html"));

  // With the fix the faulty camera is re-oriented from the trial (dropping it would leave most
  // landmarks seen by one camera) and the run completes within the clean bounds.
  const Scores before = Score(session, run, "landmarks_raw.c3d");
  const std::string run2 = dir.file("run_fix");
  r = RunKinetrace("run " + Quote(SessionWith(session, true, true, "session_fix.toml")) +
                   " --out " + Quote(run2) + " --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const nlohmann::json state = ReadJson(run2 + "/run.json");
  EXPECT_TRUE(state["fixed"].get<bool>());
  EXPECT_NE(state["fixes"].dump().find("re-oriented cam_2"), std::string::npos)
      << state["fixes"].dump();
  EXPECT_TRUE(fs::exists(run2 + "/calibration_fixed.toml"));
  const nlohmann::json after = ReadJson(run2 + "/diagnosis_after_fix.json");
  for (const auto& c : after["cameras"]) {
    using kt::reconstruct::ErrorKind;
    const ErrorKind kind = c["kind"].is_null()
                               ? ErrorKind::kNone
                               : kt::reconstruct::ErrorKindFromString(c["kind"].get<std::string>());
    EXPECT_FALSE(kt::reconstruct::VerdictFromString(c["verdict"].get<std::string>()) ==
                     kt::reconstruct::Verdict::kSystematic &&
                 (kind == ErrorKind::kCameraPose || kind == ErrorKind::kCameraBias))
        << c.dump();
  }
  const Scores sc = Score(session, run2, "landmarks_smoothed.c3d");
  EXPECT_LE(sc.landmark_rmse_m, kLandmarkBoundM);
  EXPECT_LT(sc.landmark_rmse_m, 0.5 * before.landmark_rmse_m);
  EXPECT_LE(sc.joint_angle_rmse_deg, kJointAngleBoundDeg);
  std::printf(
      "end to end (rotated camera): landmarks %.3f mm before, %.3f mm after the fix; "
      "joint angles %.3f deg\n",
      1000.0 * before.landmark_rmse_m, 1000.0 * sc.landmark_rmse_m, sc.joint_angle_rmse_deg);
}

}  // namespace
