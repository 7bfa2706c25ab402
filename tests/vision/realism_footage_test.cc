// Footage of the synth realism presets, detected and scored against the session's exact truth:
// with a rolling shutter the truth's projections are those at each row's own time (a detector
// lands on them, not on the projections at the frame's time), and the presets' footage is what
// they say (codec, rate).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "../small_lab.h"
#include "../test_support.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/realism.h"
#include "kinetrace/synthetic/scene.h"
#include "kinetrace/synthetic/session_writer.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/footage.h"
#include "kinetrace/vision/tag_tracker.h"
#include "rendered_clip.h"

namespace kt::vision {
namespace {

using kt::testing::ClipScore;
using kt::testing::TruthTag;
namespace fs = std::filesystem;

struct PresetRun {
  synthetic::SynthOptions options;
  synthetic::Scene scene;
  std::string dir;
};

// A 2-camera 640×480 walking session of 0.6 s with the preset, trial footage only.
PresetRun WritePreset(const kt::testing::TempDir& tmp, synthetic::Realism realism,
                      const std::string& name, double walk_speed_m_s = 0.0,
                      const std::function<void(synthetic::SynthOptions*)>& edit = {}) {
  PresetRun run;
  synthetic::SynthOptions& o = run.options;
  o = kt::testing::SmallLabOptions(2, 0.6, 3, walk_speed_m_s);
  synthetic::ApplyRealism(realism, &o);
  if (edit) edit(&o);
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  run.dir = tmp.file(name);
  synthetic::WriteSyntheticSession(model, o, run.dir);
  run.scene = synthetic::GenerateScene(model, o.scene);
  return run;
}

ClipScore Score(const PresetRun& run, int camera, const std::vector<std::map<int, TruthTag>>& truth,
                const AprilTagOptions& options = {}) {
  FrameReader reader(
      FootagePath(run.dir + "/trial/cam_" + std::to_string(camera), run.options.format));
  const AprilTagDetector detector("tag36h11", options);
  ClipScore score;
  Frame frame;
  for (int f = 0; reader.Next(&frame); ++f) {
    const auto detections =
        detector.Detect(frame.pixels.data(), frame.width, frame.height, frame.width);
    kt::testing::ScoreFrame(truth.at(f), detections, &score);
  }
  return kt::testing::FinishScore(score);
}

// Corner errors of the detections against two truths, over the corners where the truths differ
// by more than `min_shift_px`.
struct TwoTruths {
  int corners = 0;
  double error_a = 0.0, error_b = 0.0;  // mean corner error against each truth (px)
};

TwoTruths CompareTruths(const PresetRun& run, int camera,
                        const std::vector<std::map<int, TruthTag>>& a,
                        const std::vector<std::map<int, TruthTag>>& b, double min_shift_px) {
  FrameReader reader(
      FootagePath(run.dir + "/trial/cam_" + std::to_string(camera), run.options.format));
  const AprilTagDetector detector("tag36h11");
  TwoTruths t;
  Frame frame;
  for (int f = 0; reader.Next(&frame); ++f) {
    for (const TagDetection& d :
         detector.Detect(frame.pixels.data(), frame.width, frame.height, frame.width)) {
      const auto ia = a.at(f).find(d.id);
      const auto ib = b.at(f).find(d.id);
      if (ia == a.at(f).end() || ib == b.at(f).end() || !ia->second.visible) continue;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d& ta = ia->second.corners[k];
        const Eigen::Vector2d& tb = ib->second.corners[k];
        if ((ta - tb).norm() <= min_shift_px || (d.corners[k] - ta).norm() > 5.0) continue;
        ++t.corners;
        t.error_a += (d.corners[k] - ta).norm();
        t.error_b += (d.corners[k] - tb).norm();
      }
    }
  }
  if (t.corners > 0) {
    t.error_a /= t.corners;
    t.error_b /= t.corners;
  }
  return t;
}

TEST(RealismFootage, RollingShutterTruthIsWhereTheDetectorFindsTheTags) {
  kt::testing::TempDir tmp;
  // The webcam preset with a slower readout (60 µs per row: 29 ms) and a short exposure, so that
  // the moving tags are sharp enough to detect and shift far between rows.
  const PresetRun web =
      WritePreset(tmp, synthetic::Realism::kWebcam, "webcam", 1.2, [](synthetic::SynthOptions* o) {
        o->scene.line_delay_s = {60e-6};
        o->exposure_s = 1e-3;
        o->scene.rig.cameras = 4;
      });
  EXPECT_DOUBLE_EQ(web.scene.line_delay_s[3], 60e-6);
  // The truth at the frame's time: the same scene with global shutters.
  synthetic::SceneOptions global = web.options.scene;
  global.line_delay_s.clear();
  const skeleton::Model model = skeleton::BuiltinLowerBodyModel({1.75, 0.08, 0});
  const synthetic::Scene at_frame_time = synthetic::GenerateScene(model, global);
  int corners = 0;
  for (int c = 0; c < 4; ++c) {
    // Where the row-time truth is more than 1 px from the frame-time one (a tag moving ≥ 1 px over
    // its row's offset from the middle row, up to ±7 ms), the detector lands on the row-time one.
    const TwoTruths t = CompareTruths(web, c, kt::testing::TruthTags(web.scene, c),
                                      kt::testing::TruthTags(at_frame_time, c), 1.0);
    corners += t.corners;
    if (t.corners == 0) continue;
    EXPECT_LT(t.error_a, 0.6) << c;
    EXPECT_GT(t.error_b, 2.0 * t.error_a) << c << ": " << t.error_b << " vs " << t.error_a;
  }
  EXPECT_GE(corners, 20);
}

TEST(RealismFootage, PresetsWriteTheirCodecAtTheirRate) {
  kt::testing::TempDir tmp;
  const PresetRun lab = WritePreset(tmp, synthetic::Realism::kLab, "lab");
  EXPECT_EQ(lab.options.format, FootageFormat::kMp4);
  FrameReader reader(lab.dir + "/trial/cam_0.mp4");
  EXPECT_NEAR(reader.fps(), 60.0, 1e-6);
  EXPECT_EQ(reader.frame_count(), 36);
  // 8 Mbit/s average (the encoder may stay below the target on easy content).
  const double bits = 8.0 * static_cast<double>(fs::file_size(lab.dir + "/trial/cam_0.mp4"));
  EXPECT_LT(bits / 0.6, 1.35 * 8e6);
  EXPECT_GT(bits / 0.6, 0.5e6);
  // Detections on lab footage sit at a few tenths of a pixel from the truth.
  const ClipScore s = Score(lab, 0, kt::testing::TruthTags(lab.scene, 0));
  EXPECT_GT(s.detected, 60);
  EXPECT_LT(s.rms, 0.4);
}

// On webcam footage (8 ms of motion blur, optics blur 0.9 px, H.264 at 2 Mbit/s) libapriltag
// finds more of the tags on the sharpened image, none of them spurious, their corners (refined
// on the original image) as accurate as without.
TEST(RealismFootage, SharpeningFindsMoreBlurredTags) {
  kt::testing::TempDir tmp;
  const PresetRun web = WritePreset(tmp, synthetic::Realism::kWebcam, "webcam", 1.2);
  long plain_found = 0, sharp_found = 0, visible = 0;
  for (int c = 0; c < 2; ++c) {
    const auto truth = kt::testing::TruthTags(web.scene, c);
    AprilTagOptions sharp;
    sharp.sharpening = 3.0;
    const ClipScore p = Score(web, c, truth), s = Score(web, c, truth, sharp);
    std::printf("  camera %d: %ld visible; found %ld plain (RMS %.3f px), %ld sharpened (%.3f)\n",
                c, p.visible, p.detected, p.rms, s.detected, s.rms);
    EXPECT_EQ(s.spurious, 0) << c;
    EXPECT_LT(s.rms, p.rms + 0.05) << c;
    plain_found += p.detected;
    sharp_found += s.detected;
    visible += p.visible;
  }
  EXPECT_GT(visible, 100);
  EXPECT_GE(sharp_found, plain_found + visible / 20);
}

// The tracker on webcam footage: with the pattern search, tags libapriltag loses under the blur
// are found again for the frames after (more found, no worse corners), and with the search off
// they are not (Stats::searched 0). What the search brings back includes tags moving 20–35 px
// per frame (5–9 px of motion blur), which the pattern fit's isotropic blur fits up to ≈ 2 px
// off: at most 1 % of the tags found may be more than 2 px off (ClipScore::spurious).
TEST(RealismFootage, TrackerFindsBlurredTagsAgainByTheirPattern) {
  kt::testing::TempDir tmp;
  const PresetRun web = WritePreset(tmp, synthetic::Realism::kWebcam, "webcam", 1.2,
                                    [](synthetic::SynthOptions* o) { o->scene.seconds = 1.5; });
  const auto run = [&](int camera, int search_frames, TagTracker::Stats* stats) {
    FrameReader reader(
        FootagePath(web.dir + "/trial/cam_" + std::to_string(camera), web.options.format));
    const auto truth = kt::testing::TruthTags(web.scene, camera);
    TagTrackerOptions o;
    o.pattern_search_frames = search_frames;
    TagTracker tracker("tag36h11", o);
    ClipScore score;
    Frame frame;
    for (int f = 0; reader.Next(&frame); ++f) {
      kt::testing::ScoreFrame(
          truth.at(f), tracker.Track(frame.pixels.data(), frame.width, frame.height, frame.width),
          &score);
    }
    *stats = tracker.stats();
    return kt::testing::FinishScore(score);
  };
  long off = 0, on = 0, searched = 0;
  for (int c = 0; c < 2; ++c) {
    TagTracker::Stats s_off, s_on;
    const ClipScore a = run(c, 0, &s_off), b = run(c, 10, &s_on);
    std::printf(
        "  camera %d: %ld visible; tracker found %ld without the pattern search (RMS %.3f px), "
        "%ld with it (%.3f px, %ld found by the search)\n",
        c, a.visible, a.detected, a.rms, b.detected, b.rms, s_on.searched);
    EXPECT_EQ(s_off.searched, 0);
    EXPECT_LE(b.spurious, b.detected / 100) << c;
    EXPECT_LT(b.rms, a.rms + 0.06) << c;
    off += a.detected;
    on += b.detected;
    searched += s_on.searched;
  }
  EXPECT_GT(searched, 0);
  EXPECT_GT(on, off + searched / 2);
}

}  // namespace
}  // namespace kt::vision
