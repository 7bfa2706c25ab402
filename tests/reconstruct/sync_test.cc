// EstimateSync (reconstruct/sync.h) on synthetic scenes without rendering: the visible tag
// landmarks' exact projections plus pixel noise (synthetic::ProjectedSyncPoints), cameras
// started seconds apart, at other actual rates, repeating frames; the truth is the scene's own
// camera timing.
#include "kinetrace/reconstruct/sync.h"
#include "kinetrace/reconstruct/sync_session.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/builtin_model.h"
#include "kinetrace/synthetic/faults.h"
#include "kinetrace/synthetic/scene.h"
#include "kinetrace/synthetic/sync_truth.h"

namespace kt::reconstruct {
namespace {

const skeleton::Model& Model() {
  static const skeleton::Model model = skeleton::BuiltinLowerBodyModel();
  return model;
}

synthetic::Scene MakeScene(std::uint64_t seed, const std::vector<std::string>& faults,
                           double seconds, double walk_speed = 1.2) {
  synthetic::SceneOptions o;
  o.seconds = seconds;
  o.seed = seed;
  o.walk.speed_m_s = walk_speed;
  o.walk.start_x_m = -0.5 * walk_speed * seconds;
  for (const std::string& f : faults) o.faults.push_back(synthetic::ParseFault(f));
  return synthetic::GenerateScene(Model(), o);
}

// The estimated reference time of camera c's frame k minus the true one (s).
double TimeError(const synthetic::Scene& scene, const CameraSync& cs, int c, double k) {
  const synthetic::TrueTiming t = synthetic::TrueCameraTiming(scene, c);
  return cs.FrameTime(k, scene.fps) - (t.frame0_s + k / (scene.fps * t.rate_ratio));
}

TEST(Sync, StartOffsetsOfSecondsAreFoundToTheFrameAndSubFrame) {
  const synthetic::Scene scene =
      MakeScene(3,
                {"camera=1,start_offset_s=1.2345", "camera=2,start_offset_s=-0.61",
                 "camera=3,start_offset_s=0.0042"},
                5.0, 0.6);
  SyncOptions o;
  o.fps = scene.fps;
  o.max_offset_s = 3.0;
  const SyncResult r =
      EstimateSync(synthetic::ProjectedSyncPoints(scene, 0.3, 7), scene.true_rig, o);
  for (const CameraSync& cs : r.cameras)
    EXPECT_TRUE(cs.status == SyncStatus::kSynced || cs.status == SyncStatus::kReference)
        << cs.name << ": " << cs.message;
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r.cameras[0].status, SyncStatus::kReference);
  for (int c = 1; c < 4; ++c) {
    const CameraSync& cs = r.cameras[c];
    SCOPED_TRACE(cs.name + ": " + cs.message);
    const synthetic::TrueTiming t = synthetic::TrueCameraTiming(scene, c);
    EXPECT_EQ(cs.frame_offset, static_cast<int>(std::lround(-t.frame0_s * scene.fps)));
    EXPECT_LT(std::abs(TimeError(scene, cs, c, 0.0)), 0.5e-3);
    EXPECT_LT(std::abs(TimeError(scene, cs, c, 150.0)), 0.5e-3);
  }
}

// A camera on a clock 1000 ppm slow (59.94 Hz footage said to be 60) and one 80 ppm fast, started
// apart: over 12 s the slow one drifts 0.7 frames. Offsets and rates are found; each camera's
// frame times are right to 0.5 ms over the whole take.
TEST(Sync, ClockRatesAreFoundToTenPpm) {
  const synthetic::Scene scene =
      MakeScene(5,
                {"camera=1,fps_actual=59.94", "camera=1,start_offset_s=0.37",
                 "camera=3,drift_ppm=80", "camera=3,start_offset_s=-1.9"},
                24.0, 0.15);
  SyncOptions o;
  o.fps = scene.fps;
  o.max_offset_s = 3.0;
  const SyncResult r =
      EstimateSync(synthetic::ProjectedSyncPoints(scene, 0.3, 8), scene.true_rig, o);
  ASSERT_TRUE(r.ok());
  for (int c = 1; c < 4; ++c) {
    const CameraSync& cs = r.cameras[c];
    SCOPED_TRACE(cs.name + ": " + cs.message);
    const synthetic::TrueTiming t = synthetic::TrueCameraTiming(scene, c);
    if (t.rate_ratio != 1.0) {
      EXPECT_TRUE(cs.rate_fitted);
    }
    EXPECT_NEAR(cs.rate_ratio, t.rate_ratio, 10e-6);
    for (const double k : {0.0, 600.0, 1200.0}) {
      if (k < scene.CameraFrames(c)) {
        EXPECT_LT(std::abs(TimeError(scene, cs, c, k)), 0.5e-3) << k;
      }
    }
  }
}

// A camera that repeats a frame now and then (its sensor missed one; the container keeps the
// count): every repeated frame is named, and the timing stays right.
TEST(Sync, RepeatedFramesAreFound) {
  const synthetic::Scene scene =
      MakeScene(11, {"camera=2,drop=0.03", "camera=2,start_offset_s=0.8"}, 5.0, 0.6);
  SyncOptions o;
  o.fps = scene.fps;
  o.max_offset_s = 2.0;
  const auto points = synthetic::ProjectedSyncPoints(scene, 0.3, 9);
  const SyncResult r = EstimateSync(points, scene.true_rig, o);
  ASSERT_TRUE(r.ok());
  const CameraSync& cs = r.cameras[2];
  SCOPED_TRACE(cs.message);
  // The repeated frames in which camera 2 sees at least 6 points that another camera sees at the
  // same instant (the others cannot be judged: nothing to compare them with).
  std::vector<int> truth;
  int unjudged = 0;
  for (int f = 1; f < scene.CameraFrames(2); ++f) {
    if (scene.source_frame[2][f] == f) continue;
    const double t = scene.CaptureTime(2, f);
    int shared = 0;
    for (int c : {0, 1, 3}) {
      const long k = std::lround((t - scene.time_offset_s[c]) * scene.fps);
      if (k < 0 || k >= scene.CameraFrames(c)) continue;
      for (const SyncPoint& p : points[2][f]) {
        for (const SyncPoint& q : points[c][k]) shared += p.key == q.key;
      }
    }
    (shared >= 6 ? truth.push_back(f) : void(++unjudged));
  }
  ASSERT_GE(truth.size(), 3u);
  std::vector<int> found;
  for (const int f : cs.repeated_frames) {
    if (std::find(truth.begin(), truth.end(), f) != truth.end()) found.push_back(f);
  }
  EXPECT_EQ(found, truth);
  // None named that is not repeated.
  for (const int f : cs.repeated_frames) EXPECT_NE(scene.source_frame[2][f], f) << f;
  EXPECT_LT(std::abs(TimeError(scene, cs, 2, 100.0)), 0.5e-3);
  for (int c : {1, 3}) EXPECT_TRUE(r.cameras[c].repeated_frames.empty()) << r.cameras[c].name;
}

// Walking in place repeats every gait cycle: the offsets one cycle apart agree as well as the
// true one, and the sync says so instead of picking one.
TEST(Sync, APeriodicMotionIsAmbiguous) {
  const synthetic::Scene scene = MakeScene(4, {"camera=1,start_offset_s=0.5"}, 5.0, 0.0);
  SyncOptions o;
  o.fps = scene.fps;
  o.max_offset_s = 2.5;
  const SyncResult r =
      EstimateSync(synthetic::ProjectedSyncPoints(scene, 0.3, 3), scene.true_rig, o);
  EXPECT_FALSE(r.ok());
  bool ambiguous = false;
  for (const CameraSync& cs : r.cameras) {
    if (cs.status != SyncStatus::kAmbiguous) continue;
    ambiguous = true;
    EXPECT_GE(cs.rivals.size(), 2u);
    EXPECT_NE(cs.message.find("agree about equally well"), std::string::npos);
  }
  EXPECT_TRUE(ambiguous);
}

// A camera that started 4.5 s late into a 5 s take, searched within ±1 s: too little footage
// to decide, and it says so rather than guessing. A camera that sees no point the others see:
// no overlap.
TEST(Sync, NoAgreementIsNotAGuess) {
  const synthetic::Scene scene = MakeScene(2, {"camera=3,start_offset_s=4.5"}, 5.0, 0.6);
  SyncOptions o;
  o.fps = scene.fps;
  o.max_offset_s = 1.0;
  auto points = synthetic::ProjectedSyncPoints(scene, 0.3, 3);
  SyncResult r = EstimateSync(points, scene.true_rig, o);
  EXPECT_EQ(r.cameras[3].status, SyncStatus::kInsufficient)
      << r.cameras[3].message << " " << r.cameras[3].residual_px << " " << r.cameras[3].points;
  EXPECT_NE(r.cameras[3].message.find("too short to decide"), std::string::npos);
  for (int c = 1; c < 3; ++c) EXPECT_EQ(r.cameras[c].status, SyncStatus::kSynced);
  for (auto& f : points[2]) {
    for (SyncPoint& p : f) p.key += 1000000;  // another subject's tags
  }
  r = EstimateSync(points, scene.true_rig, o);
  EXPECT_EQ(r.cameras[2].status, SyncStatus::kNoOverlap) << r.cameras[2].message;
}

TEST(Sync, BadOptionsThrow) {
  const synthetic::Scene scene = MakeScene(2, {}, 0.5, 0.6);
  const auto pts = synthetic::ProjectedSyncPoints(scene, 0.0, 1);
  SyncOptions o;
  EXPECT_THROW(EstimateSync(pts, scene.true_rig, o), Error);  // fps 0
  o.fps = 60;
  o.reference = 7;
  EXPECT_THROW(EstimateSync(pts, scene.true_rig, o), Error);
  o.reference = 0;
  EXPECT_THROW(EstimateSync({pts[0]}, scene.true_rig, o), Error);
}

}  // namespace
}  // namespace kt::reconstruct

namespace kt::reconstruct {
namespace {

// SessionWithSync: the synced cameras' keys set, the reference reset; any camera not placed is an
// error naming the session and each such camera with its status and why.
TEST(SyncSession, SessionWithSyncSetsTheKeysOrNamesWhatFailed) {
  Rig rig;
  for (const char* name : {"a", "b", "c"}) {
    Camera cam(name, 640, 480, 500.0, 500.0, 320.0, 240.0, 0.0, DistortionModel::kRadialTangential,
               {0.0, 0.0, 0.0, 0.0});
    rig.Add(cam);
  }
  Session session;
  session.path = "walk.toml";
  session.fps = 60;
  for (const char* name : {"a", "b", "c"}) session.cameras.push_back({name, "", "", 5, 0.001, ""});
  SyncResult r;
  r.cameras.resize(3);
  r.cameras[0].status = SyncStatus::kReference;
  r.cameras[1].status = SyncStatus::kSynced;
  r.cameras[1].frame_offset = -24;
  r.cameras[1].time_offset_s = 0.002;
  r.cameras[1].rate_ratio = 0.999;
  r.cameras[2].status = SyncStatus::kSynced;
  r.cameras[2].frame_offset = 7;
  const Session s = SessionWithSync(session, rig, r);
  EXPECT_EQ(s.cameras[0].frame_offset, 0);
  EXPECT_EQ(s.cameras[0].time_offset_s, 0.0);
  EXPECT_EQ(s.cameras[1].frame_offset, -24);
  EXPECT_EQ(s.cameras[1].time_offset_s, 0.002);
  EXPECT_EQ(s.cameras[1].rate_ratio, 0.999);
  EXPECT_EQ(s.cameras[2].frame_offset, 7);
  r.cameras[2].status = SyncStatus::kAmbiguous;
  r.cameras[2].message = "frame offsets 7, 73 agree about equally well";
  try {
    SessionWithSync(session, rig, r);
    ADD_FAILURE() << "accepted an ambiguous camera";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
    EXPECT_NE(m.find("walk.toml"), std::string::npos) << m;
    EXPECT_NE(m.find("camera 'c': ambiguous: frame offsets 7, 73"), std::string::npos) << m;
    EXPECT_EQ(m.find("camera 'b'"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace kt::reconstruct
