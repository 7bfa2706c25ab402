// Soft-tissue artefact on rendered footage: the reconstruction follows the skin (tags moving
// against their bones), the decision stage reports the moving distances as soft tissue — not a
// camera, scale or any systematic error — and without soft tissue reports none.
#include <gtest/gtest.h>

#include <string>

#include "../small_lab.h"
#include "../test_support.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/score.h"
#include "kinetrace/synthetic/session_writer.h"

namespace kt::reconstruct {
namespace {

struct SoftTissueRun {
  synthetic::PositionScore to_bone, to_skin;
  Diagnosis diagnosis;
};

SoftTissueRun RunScene(double soft_tissue) {
  kt::testing::TempDir tmp;
  synthetic::SynthOptions o = kt::testing::SmallLabOptions(4, 1.0, 2);
  o.scene.soft_tissue = soft_tissue;
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  const std::string dir = tmp.file("s");
  synthetic::WriteSyntheticSession(model, o, dir);
  const Session session = ReadSessionToml(dir + "/session.toml");
  const Rig rig = ReadCalibrationToml(dir + "/calibration_true.toml");
  ReconstructOptions options;
  options.threads = 2;
  const ReconstructionResult r = ReconstructSession(session, rig, options);
  SoftTissueRun run;
  const MarkerTrajectories bone = ReadMarkerFile(dir + "/truth/landmarks.c3d").data;
  run.to_bone = synthetic::PositionRms(bone, r.landmarks);
  run.to_skin = soft_tissue > 0.0
                    ? synthetic::PositionRms(ReadMarkerFile(dir + "/truth/landmarks_skin.c3d").data,
                                             r.landmarks)
                    : run.to_bone;
  run.diagnosis = Diagnose(rig, r.landmarks, r.observations, session.tag_size_m);
  return run;
}

int SoftTissuePairs(const Diagnosis& d) {
  int n = 0;
  for (const DistanceDiagnosis& dd : d.distances) n += dd.kind == ErrorKind::kSoftTissue;
  return n;
}

TEST(SoftTissue, ReconstructionFollowsTheSkinAndTheVerdictSaysSoftTissueNotACamera) {
  const SoftTissueRun skin = RunScene(1.0);
  std::printf("soft tissue 1: landmarks %.2f mm from the skin, %.2f mm from the bone; %s\n",
              1e3 * skin.to_skin.rms_m, 1e3 * skin.to_bone.rms_m,
              skin.diagnosis.findings.empty() ? "" : skin.diagnosis.findings.front().c_str());
  ASSERT_GT(skin.to_skin.samples, 500);
  EXPECT_LT(skin.to_skin.rms_m, 0.001);
  EXPECT_GT(skin.to_bone.rms_m, 3.0 * skin.to_skin.rms_m);
  EXPECT_FALSE(skin.diagnosis.systematic);
  for (const CameraDiagnosis& c : skin.diagnosis.cameras) EXPECT_FALSE(c.systematic) << c.name;
  EXPECT_GE(SoftTissuePairs(skin.diagnosis), 1);
  // Rigid tags: nothing called soft tissue.
  const SoftTissueRun rigid = RunScene(0.0);
  EXPECT_FALSE(rigid.diagnosis.systematic);
  EXPECT_EQ(SoftTissuePairs(rigid.diagnosis), 0);
}

}  // namespace
}  // namespace kt::reconstruct
