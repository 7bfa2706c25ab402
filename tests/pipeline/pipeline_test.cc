// The pipeline library in-process on small rendered synthetic sessions (3 cameras, 640×480,
// 1.5 s, the lab of tests/apps/run_e2e_test.cc): a clean run through every stage, resuming
// with `from` on the artefacts left by a run, the stop on a systematic verdict (a rotated
// camera in the claimed calibration), and the fix path.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/session.h"
#include "kinetrace/pipeline/artefacts.h"
#include "kinetrace/pipeline/run.h"
#include "kinetrace/pipeline/stages.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/session_writer.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::pipeline::Artefact;
using kt::pipeline::ArtefactLayout;
using kt::pipeline::Stage;

// Renders a session into `dir` (footage and the claimed calibration, with `fault` if given;
// textured walls behind the subject with `textured`).
void Render(const std::string& dir, const std::string& fault, bool textured = false) {
  kt::synthetic::SynthOptions o;
  o.scene.rig.cameras = 3;
  o.scene.rig.width = 640;
  o.scene.rig.height = 480;
  o.scene.rig.volume_x_m = 1.2;
  o.scene.rig.volume_z_m = 1.2;
  o.scene.rig.horizontal_fov_deg = 50.0;
  o.scene.rig.distance_margin_m = 1.0;
  o.scene.rig.arc_deg = 120.0;
  o.scene.rig.arc_centre_deg = 60.0;
  o.scene.walk.speed_m_s = 0.0;
  o.scene.walk.start_x_m = 0.0;
  o.scene.render_bodies = false;
  o.scene.seconds = 1.5;
  if (!fault.empty()) o.scene.faults.push_back(kt::synthetic::ParseFault(fault));
  o.calibration_seconds = 0.5;
  o.textured_background = textured;
  o.threads = 2;
  kt::skeleton::BuiltinModelOptions mo;
  mo.tag_size_m = 0.08;
  kt::synthetic::WriteSyntheticSession(kt::skeleton::BuiltinLowerBodyModel(mo), o, dir);
}

// Writes a copy of the session in `dir` changed by `change` as `name`, returning its path.
template <typename F>
std::string SessionCopy(const std::string& dir, const char* name, F change) {
  kt::Session s = kt::ReadSessionToml(dir + "/session.toml");
  change(&s);
  const std::string path = dir + "/" + name;
  kt::WriteSessionToml(s, path);
  return path;
}

// The session with [diagnose] fix set.
std::string SessionWithFix(const std::string& dir) {
  return SessionCopy(dir, "session_fix.toml", [](kt::Session* s) { s->diagnose_fix = true; });
}

// The session with [diagnose] continue_on_systematic set.
std::string SessionContinuing(const std::string& dir) {
  return SessionCopy(dir, "session_continue.toml",
                     [](kt::Session* s) { s->continue_on_systematic = true; });
}

// The message of the kt::Error of `kind` that `f` throws.
template <typename F>
std::string ErrorOf(F f, kt::Error::Kind kind = kt::Error::Kind::kBadInput) {
  return kt::testing::ErrorMessage(f, kind);
}

class PipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new kt::testing::TempDir();
    Render(root_->file("clean"), "");
    Render(root_->file("rotated"), "camera=1,rotate_deg=0.5");
  }
  static void TearDownTestSuite() {
    delete root_;
    root_ = nullptr;
  }
  static std::string Dir(const std::string& name) { return root_->file(name); }

  static kt::pipeline::RunSummary Run(const std::string& session, const std::string& out,
                                      Stage from = Stage::kCalibrate, Stage to = Stage::kReport) {
    kt::pipeline::RunOptions o;
    o.session = session;
    o.out_dir = out;
    o.from = from;
    o.to = to;
    o.threads = 2;
    return kt::pipeline::RunPipeline(o);
  }

  static kt::testing::TempDir* root_;
};

kt::testing::TempDir* PipelineTest::root_ = nullptr;

TEST(ArtefactLayoutTest, NamesEveryArtefactOnceAndTakesOwnPaths) {
  std::set<std::string> names;
  for (int i = 0; i < kt::pipeline::kNumArtefacts; ++i) {
    names.insert(ArtefactLayout::FileName(static_cast<Artefact>(i)));
  }
  EXPECT_EQ(names.size(), static_cast<std::size_t>(kt::pipeline::kNumArtefacts));
  ArtefactLayout layout("out");
  EXPECT_EQ(layout.Path(Artefact::kLandmarksRaw), (fs::path("out") / "landmarks_raw.c3d").string());
  layout.Set(Artefact::kReconstructReport, "");
  EXPECT_FALSE(layout.Wanted(Artefact::kReconstructReport));
  layout.Set(Artefact::kLandmarksRaw, "elsewhere/l.c3d");
  EXPECT_EQ(layout.Path(Artefact::kLandmarksRaw), "elsewhere/l.c3d");
  EXPECT_EQ(kt::pipeline::ParseStage("smooth"), Stage::kSmooth);
  EXPECT_THROW(kt::pipeline::ParseStage("nope"), kt::Error);
}

TEST_F(PipelineTest, CleanRunThenResumeFromSmooth) {
  const std::string out = Dir("run_clean");
  const kt::pipeline::RunSummary s = Run(Dir("clean") + "/session.toml", out);
  EXPECT_FALSE(s.stopped) << s.stop_reason;
  EXPECT_EQ(s.verdict, kt::reconstruct::Verdict::kRandom);
  ASSERT_EQ(s.stages.size(), 6u);
  EXPECT_GT(s.footage_seconds, 1.0);
  for (Artefact a :
       {Artefact::kCalibration, Artefact::kLandmarksRaw, Artefact::kResiduals,
        Artefact::kReconstructReport, Artefact::kDiagnosis, Artefact::kLandmarksSmoothed,
        Artefact::kLandmarksSmoothedTrc, Artefact::kDerivatives, Artefact::kSmoothingReport,
        Artefact::kCoordinates, Artefact::kMarkerErrors, Artefact::kFitReport, Artefact::kReport,
        Artefact::kRunState}) {
    EXPECT_TRUE(s.layout.Exists(a)) << ArtefactLayout::FileName(a);
  }
  EXPECT_FALSE(s.layout.Exists(Artefact::kLandmarksFixed));

  // Resume: the later stages reuse the artefacts and write the same results.
  const std::string smoothed = kt::ReadFileToString(s.layout.Path(Artefact::kLandmarksSmoothed));
  const std::string coordinates = kt::ReadFileToString(s.layout.Path(Artefact::kCoordinates));
  const auto raw_time = fs::last_write_time(s.layout.Path(Artefact::kLandmarksRaw));
  fs::remove(s.layout.Path(Artefact::kLandmarksSmoothed));
  const kt::pipeline::RunSummary r = Run(Dir("clean") + "/session.toml", out, Stage::kSmooth);
  ASSERT_EQ(r.stages.size(), 3u);
  EXPECT_EQ(r.stages[0].stage, "smooth");
  EXPECT_EQ(r.verdict, kt::reconstruct::Verdict::kRandom);  // from run.json
  EXPECT_EQ(fs::last_write_time(r.layout.Path(Artefact::kLandmarksRaw)), raw_time);
  EXPECT_EQ(kt::ReadFileToString(r.layout.Path(Artefact::kLandmarksSmoothed)), smoothed);
  EXPECT_EQ(kt::ReadFileToString(r.layout.Path(Artefact::kCoordinates)), coordinates);

  // Resuming without an earlier run names the stage to run first.
  const std::string m =
      ErrorOf([&] { Run(Dir("clean") + "/session.toml", Dir("run_empty"), Stage::kDiagnose); });
  EXPECT_NE(m.find("run from calibrate"), std::string::npos) << m;

  // A stage whose input changed is not reused: a camera's footage touched, a landmark file
  // edited. Each names the stage to run from.
  const std::string trial = kt::ReadSessionToml(Dir("clean") + "/session.toml").cameras[0].trial;
  const auto trial_time = fs::last_write_time(trial);
  fs::last_write_time(trial, trial_time + std::chrono::hours(1));
  std::string e = ErrorOf([&] { Run(Dir("clean") + "/session.toml", out, Stage::kDiagnose); });
  fs::last_write_time(trial, trial_time);
  EXPECT_NE(e.find("cannot reuse the reconstruct stage"), std::string::npos) << e;
  EXPECT_NE(e.find("--from reconstruct"), std::string::npos) << e;
  std::ofstream(s.layout.Path(Artefact::kLandmarksRaw), std::ios::app) << " ";
  e = ErrorOf([&] { Run(Dir("clean") + "/session.toml", out, Stage::kSmooth); });
  EXPECT_NE(e.find("landmarks_raw.c3d changed since"), std::string::npos) << e;
  // A failed resume leaves the folder as it was: the later artefacts are still there.
  EXPECT_TRUE(s.layout.Exists(Artefact::kCoordinates));
  // A run state with a wrong type is bad input naming run.json, not a JSON library error.
  std::string state = kt::ReadFileToString(s.layout.Path(Artefact::kRunState));
  const std::size_t at = state.find("\"fixed\": false");
  ASSERT_NE(at, std::string::npos);
  state.replace(at, std::string("\"fixed\": false").size(), "\"fixed\": \"no\"");
  std::ofstream(s.layout.Path(Artefact::kRunState)) << state;
  e = ErrorOf([&] { Run(Dir("clean") + "/session.toml", out, Stage::kReport); });
  EXPECT_NE(e.find("run.json"), std::string::npos) << e;
  EXPECT_NE(e.find("'fixed' must be true or false"), std::string::npos) << e;
}

TEST_F(PipelineTest, TheSystematicGateCannotBeBypassedAndLeavesNoStaleResults) {
  // A run that smooths and fits although systematic (continue_on_systematic), then the same
  // footage without it resumed from smooth: the run stops, and the smoothed data and joint
  // angles of the earlier run are gone rather than reported beside the new verdict.
  const std::string out = Dir("run_gate");
  const kt::pipeline::RunSummary first = Run(SessionContinuing(Dir("rotated")), out);
  EXPECT_FALSE(first.stopped);
  ASSERT_TRUE(first.layout.Exists(Artefact::kCoordinates));
  const kt::pipeline::RunSummary stopped =
      Run(Dir("rotated") + "/session.toml", out, Stage::kSmooth);
  EXPECT_TRUE(stopped.stopped);
  for (Artefact a : {Artefact::kLandmarksSmoothed, Artefact::kLandmarksSmoothedTrc,
                     Artefact::kDerivatives, Artefact::kCoordinates, Artefact::kFitReport}) {
    EXPECT_FALSE(stopped.layout.Exists(a)) << ArtefactLayout::FileName(a);
  }
  EXPECT_TRUE(stopped.layout.Exists(Artefact::kReport));

  // Re-running only the calibration forgets the verdict and everything after it, so resuming
  // from smooth cannot skip the decision stage.
  Run(Dir("rotated") + "/session.toml", out, Stage::kCalibrate, Stage::kCalibrate);
  EXPECT_FALSE(stopped.layout.Exists(Artefact::kLandmarksRaw));
  EXPECT_FALSE(stopped.layout.Exists(Artefact::kDiagnosis));
  const std::string e =
      ErrorOf([&] { Run(Dir("rotated") + "/session.toml", out, Stage::kSmooth); });
  EXPECT_NE(e.find("cannot reuse the reconstruct stage: it has not completed"), std::string::npos)
      << e;
  EXPECT_FALSE(stopped.layout.Exists(Artefact::kCoordinates));
}

TEST_F(PipelineTest, OneRunPerOutputFolder) {
  const std::string out = Dir("run_locked");
  fs::create_directories(out);
  const int fd = ::open((out + "/.kinetrace.lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);  // another run holds the folder
  const std::string e =
      ErrorOf([&] { Run(Dir("clean") + "/session.toml", out); }, kt::Error::Kind::kUsage);
  ::close(fd);
  EXPECT_NE(e.find("another kinetrace run is using the output folder"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(out + "/run.json"));
}

TEST_F(PipelineTest, InsufficientVerdictStopsUnlessTheSessionContinues) {
  // Camera 2 sees no tag during the whole trial (only the textured walls): it cannot be tested,
  // so the run must not smooth as if the decision stage had found the errors random.
  Render(Dir("blind"), "camera=2,occlude=0,10", true);
  const std::string out = Dir("run_blind");
  const kt::pipeline::RunSummary s = Run(Dir("blind") + "/session.toml", out);
  EXPECT_TRUE(s.stopped);
  EXPECT_EQ(s.verdict, kt::reconstruct::Verdict::kInsufficient);
  EXPECT_NE(s.stop_reason.find("insufficient"), std::string::npos) << s.stop_reason;
  EXPECT_TRUE(s.layout.Exists(Artefact::kReport));
  EXPECT_FALSE(s.layout.Exists(Artefact::kLandmarksSmoothed));
  const std::string diagnosis = kt::ReadFileToString(s.layout.Path(Artefact::kDiagnosis));
  EXPECT_NE(diagnosis.find("\"overall\": \"insufficient\""), std::string::npos) << diagnosis;
  EXPECT_NE(diagnosis.find("cam_2: 0 observations"), std::string::npos) << diagnosis;
  EXPECT_NE(kt::ReadFileToString(s.layout.Path(Artefact::kReport)).find("Too few observations"),
            std::string::npos);

  // continue_on_systematic covers an insufficient verdict as well.
  const kt::pipeline::RunSummary c = Run(SessionContinuing(Dir("blind")), out, Stage::kSmooth);
  EXPECT_FALSE(c.stopped) << c.stop_reason;
  EXPECT_TRUE(c.layout.Exists(Artefact::kLandmarksSmoothed));
}

TEST_F(PipelineTest, SystematicVerdictStopsThenFixResolves) {
  const std::string out = Dir("run_rotated");
  const kt::pipeline::RunSummary s = Run(Dir("rotated") + "/session.toml", out);
  EXPECT_TRUE(s.stopped);
  EXPECT_EQ(s.verdict, kt::reconstruct::Verdict::kSystematic);
  EXPECT_NE(s.stop_reason.find("systematic"), std::string::npos);
  EXPECT_TRUE(s.layout.Exists(Artefact::kDiagnosis));
  EXPECT_TRUE(s.layout.Exists(Artefact::kReport));  // the report tells why
  EXPECT_FALSE(s.layout.Exists(Artefact::kLandmarksSmoothed));
  ASSERT_FALSE(s.stages.empty());
  EXPECT_EQ(s.stages.back().stage, "report");

  // The diagnose stage on its own, with the fixes, into a layout of its own.
  ArtefactLayout layout = s.layout;
  const std::string fixed_dir = Dir("fixed_only");
  fs::create_directories(fixed_dir);
  for (Artefact a : {Artefact::kDiagnosis, Artefact::kDiagnosisAfterFix, Artefact::kLandmarksFixed,
                     Artefact::kResidualsFixed, Artefact::kCalibrationFixed}) {
    layout.Set(a, (fs::path(fixed_dir) / ArtefactLayout::FileName(a)).string());
  }
  kt::pipeline::DiagnoseStageOptions o;
  o.fix = true;
  o.diagnose.threads = 2;
  const kt::pipeline::DiagnoseStageResult d =
      kt::pipeline::DiagnoseStage(kt::ReadSessionToml(Dir("rotated") + "/session.toml"), layout, o);
  EXPECT_EQ(d.verdict, kt::reconstruct::Verdict::kSystematic);
  EXPECT_TRUE(d.fixed);
  EXPECT_EQ(d.verdict_after_fix, kt::reconstruct::Verdict::kRandom) << d.summary;
  EXPECT_FALSE(d.fixes.empty());
  for (Artefact a : {Artefact::kDiagnosis, Artefact::kDiagnosisAfterFix, Artefact::kLandmarksFixed,
                     Artefact::kResidualsFixed}) {
    EXPECT_TRUE(layout.Exists(a)) << ArtefactLayout::FileName(a);
  }

  // Resumed from diagnose with [diagnose] fix = true: the fixed landmarks go on to the end.
  const kt::pipeline::RunSummary f = Run(SessionWithFix(Dir("rotated")), out, Stage::kDiagnose);
  EXPECT_FALSE(f.stopped) << f.stop_reason;
  EXPECT_TRUE(f.fixed);
  EXPECT_TRUE(f.layout.Exists(Artefact::kLandmarksFixed));
  EXPECT_TRUE(f.layout.Exists(Artefact::kCoordinates));
  EXPECT_NE(kt::ReadFileToString(f.layout.Path(Artefact::kSmoothingReport))
                .find(ArtefactLayout::FileName(Artefact::kLandmarksFixed)),
            std::string::npos);
}

}  // namespace
