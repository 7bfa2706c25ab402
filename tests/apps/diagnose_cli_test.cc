// kinetrace diagnose end to end: inputs written as `reconstruct` writes them (landmarks C3D,
// observation table, calibration TOML).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_support.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "kinetrace/synthetic/faults.h"
#include "reconstruct/diagnose_scene.h"

namespace kt {
namespace {

using kt::testing::Quote;
using kt::testing::RunKinetrace;

struct Inputs {
  std::string c3d, table, calibration;
};

Inputs WriteInputs(const reconstruct::diagtest::DiagScene& s, const kt::testing::TempDir& dir) {
  Inputs in{dir.file("landmarks.c3d"), dir.file("observations.csv"), dir.file("calibration.toml")};
  WriteC3d(in.c3d, s.result.landmarks);
  reconstruct::WriteObservationTable(in.table, s.result, s.claimed);
  WriteCalibrationToml(in.calibration, s.claimed);
  return in;
}

std::string Args(const Inputs& in) {
  return "diagnose " + Quote(in.c3d) + " --residuals " + Quote(in.table) + " --calibration " +
         Quote(in.calibration) + " --tag-size 0.06";
}

TEST(DiagnoseCli, LateCameraIsSystematicAndFixIsRandom) {
  const std::string fault = "camera=3,time_offset_ms=8";
  const auto s = reconstruct::diagtest::MakeDiagScene(101, {fault});
  kt::testing::TempDir dir;
  const Inputs in = WriteInputs(s, dir);
  const std::string report = dir.file("report.json");
  const auto r = RunKinetrace(Args(in) + " --report " + Quote(report));
  EXPECT_EQ(r.exit_code, 4) << r.all;
  EXPECT_NE(r.out.find("SYSTEMATIC"), std::string::npos) << r.out;
  std::ifstream f(report);
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["overall"], "systematic");
  EXPECT_EQ(j["cameras"][3]["name"], "cam_3");
  ASSERT_TRUE(j["cameras"][3]["kind"].is_string());
  EXPECT_EQ(reconstruct::ErrorKindFromString(j["cameras"][3]["kind"].get<std::string>()),
            synthetic::ParseFault(fault).ExpectedKind());
  EXPECT_NEAR(j["cameras"][3]["time_offset_ms"].get<double>(), 8.0, 0.5);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(j["cameras"][c]["verdict"], "random");

  const std::string fixed = dir.file("fixed.c3d");
  const std::string fixed_table = dir.file("fixed.csv");
  const auto g = RunKinetrace(Args(in) + " --fix --out " + Quote(fixed) + " --fixed-residuals " +
                              Quote(fixed_table));
  EXPECT_EQ(g.exit_code, 0) << g.all;
  EXPECT_NE(g.out.find("re-timed cam_3"), std::string::npos) << g.out;
  const C3dFile back = ReadC3d(fixed);
  EXPECT_EQ(back.data.num_markers(), s.result.landmarks.num_markers());
  EXPECT_GT(back.data.ValidFraction(), 0.8 * s.result.landmarks.ValidFraction());
  // The fixed outputs diagnose random in turn.
  const auto h = RunKinetrace("diagnose " + Quote(fixed) + " --residuals " + Quote(fixed_table) +
                              " --calibration " + Quote(in.calibration) + " --tag-size 0.06");
  EXPECT_EQ(h.exit_code, 0) << h.all;
}

TEST(DiagnoseCli, CleanSceneExitsZero) {
  const auto s = reconstruct::diagtest::MakeDiagScene(102);
  kt::testing::TempDir dir;
  const Inputs in = WriteInputs(s, dir);
  const auto r = RunKinetrace(Args(in));
  EXPECT_EQ(r.exit_code, 0) << r.all;
  EXPECT_NE(r.out.find("random"), std::string::npos);
}

TEST(DiagnoseCli, HeaderOnlyResidualTableIsInsufficient) {
  const auto s = reconstruct::diagtest::MakeDiagScene(104, {}, 1.0, 0.5);
  kt::testing::TempDir dir;
  const Inputs in = WriteInputs(s, dir);
  {
    std::ofstream header(in.table);
    header << "frame,time_s,landmark,camera,u,v,residual_u,residual_v,used\n";
  }
  const std::string report = dir.file("report.json");
  const auto r = RunKinetrace(Args(in) + " --report " + Quote(report));
  EXPECT_EQ(r.exit_code, 5) << r.all;
  EXPECT_NE(r.out.find("INSUFFICIENT"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("consistent with detector noise"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cam_0: 0 observations (needs ≥ 30)"), std::string::npos) << r.out;
  std::ifstream f(report);
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["overall"], "insufficient");
  for (const auto& c : j["cameras"]) EXPECT_EQ(c["verdict"], "insufficient") << c.dump();
}

TEST(DiagnoseCli, LandmarksShiftedAgainstTheirTableAreBadInput) {
  const auto s = reconstruct::diagtest::MakeDiagScene(105, {}, 1.0, 0.5);
  kt::testing::TempDir dir;
  const Inputs in = WriteInputs(s, dir);
  MarkerTrajectories shifted = s.result.landmarks;
  for (std::size_t f = 0; f < shifted.num_frames(); ++f) {
    for (std::size_t m = 0; m < shifted.num_markers(); ++m) {
      if (!shifted.valid(f, m)) continue;
      shifted.SetSample(f, m, shifted.position(f, m) + Eigen::Vector3d(0.3, 0.0, 0.0),
                        shifted.residual(f, m), shifted.camera_mask(f, m));
    }
  }
  WriteC3d(in.c3d, shifted);
  const auto r = RunKinetrace(Args(in));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("landmarks and residual table do not belong together"), std::string::npos)
      << r.all;
  EXPECT_NE(r.all.find(in.c3d), std::string::npos) << r.all;
  EXPECT_NE(r.all.find(in.table), std::string::npos) << r.all;
}

TEST(DiagnoseCli, HelpDocumentsTheExitCodeAndErrorsAreBadInput) {
  const auto help = RunKinetrace("diagnose --help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("4 systematic"), std::string::npos) << help.out;
  EXPECT_NE(help.out.find("5 insufficient"), std::string::npos) << help.out;
  const auto run_help = RunKinetrace("run --help");
  EXPECT_NE(run_help.out.find("5 when on an insufficient"), std::string::npos) << run_help.out;
  const auto s = reconstruct::diagtest::MakeDiagScene(103, {}, 1.0, 0.5);
  kt::testing::TempDir dir;
  const Inputs in = WriteInputs(s, dir);
  {
    std::ofstream bad(in.table);
    bad << "frame,time_s,landmark,camera,u,v,residual_u,residual_v,used\n0,0,nope,cam_0,1,2,,,0\n";
  }
  const auto r = RunKinetrace(Args(in));
  EXPECT_EQ(r.exit_code, 3) << r.all;
  EXPECT_NE(r.all.find("unknown landmark"), std::string::npos) << r.all;
  const auto u = RunKinetrace(Args(in) + " --out x.c3d");
  EXPECT_EQ(u.exit_code, 2) << u.all;
}

}  // namespace
}  // namespace kt
