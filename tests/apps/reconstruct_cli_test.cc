// End-to-end tests of `kinetrace reconstruct` on rendered synthetic footage: the landmarks C3D
// (residuals, camera masks) and the observation table against the exact ground truth, both
// invocation forms, and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <tuple>

#include "cli_support.h"
#include "kinetrace/core/io/c3d.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/marker_file.h"
#include "kinetrace/core/session.h"
#include "kinetrace/reconstruct/reconstruction.h"
#include "test_support.h"

namespace {

namespace fs = std::filesystem;
using kt::testing::Quote;
using kt::testing::RunKinetrace;
using kt::testing::TempDir;

// One small rendered session shared by the tests of this file (rendered once).
class ReconstructCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    session_ = dir_->file("s");
    const auto r = RunKinetrace("synth --out " + Quote(session_) +
                                " --cameras 3 --resolution 640x480 --seconds 0.4 --volume 1.2x1.2 "
                                "--walk-speed 0 --tag-size 0.08 --fov 50 --no-bodies "
                                "--calibration-seconds 0.4 --quiet");
    ASSERT_EQ(r.exit_code, 0) << r.all;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static TempDir* dir_;
  static std::string session_;
};
TempDir* ReconstructCli::dir_ = nullptr;
std::string ReconstructCli::session_;

TEST_F(ReconstructCli, SessionGivesLandmarksNearTheTruthWithResidualsAndMasks) {
  const std::string out = dir_->file("out/landmarks.c3d");
  const std::string report = dir_->file("out/report.json");
  const auto r =
      RunKinetrace("reconstruct --session " + Quote(session_ + "/session.toml") + " --out " +
                   Quote(out) + " --report " + Quote(report) + " --threads 2 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  const kt::MarkerTrajectories got = kt::ReadMarkerFile(out).data;
  const kt::MarkerTrajectories truth = kt::ReadMarkerFile(session_ + "/truth/landmarks.c3d").data;
  ASSERT_EQ(got.num_frames(), truth.num_frames());
  ASSERT_EQ(got.num_markers(), 120u);
  EXPECT_EQ(got.source_unit(), kt::LengthUnit::kMillimetre);
  double sum = 0.0;
  long n = 0, with_residual = 0, with_mask = 0;
  for (std::size_t m = 0; m < got.num_markers(); ++m) {
    const auto t = truth.FindMarker(got.marker_names()[m]);
    ASSERT_TRUE(t.has_value()) << got.marker_names()[m];
    for (std::size_t f = 0; f < got.num_frames(); ++f) {
      if (!got.valid(f, m)) continue;
      sum += (got.position(f, m) - truth.position(f, *t)).squaredNorm();
      ++n;
      with_residual += std::isfinite(got.residual(f, m)) && got.residual(f, m) >= 0.0 ? 1 : 0;
      // At least two cameras in the mask of every triangulated sample.
      const std::uint64_t mask = got.camera_mask(f, m);
      with_mask += (mask & (mask - 1)) != 0 ? 1 : 0;
    }
  }
  ASSERT_GT(n, 40);  // 3 cameras 120° apart: a tag faces two of them only part of the time
  EXPECT_EQ(with_residual, n);
  EXPECT_EQ(with_mask, n);
  // Rendered 640×480 footage, tags of 25–45 px: a few millimetres at most.
  EXPECT_LT(std::sqrt(sum / n), 0.004);

  // The observation table: one row per 2-D observation, in the OpenCV pixel convention, close
  // to the truth projections.
  const std::string residuals = dir_->file("out/landmarks_residuals.csv");
  ASSERT_TRUE(fs::exists(residuals));
  const kt::Rig rig = kt::ReadCalibrationToml(session_ + "/calibration_claimed.toml");
  const auto obs = kt::reconstruct::ReadObservationTable(residuals, got.marker_names(), rig);
  ASSERT_GT(obs.size(), 2u * static_cast<std::size_t>(n));
  std::map<std::tuple<int, std::string, std::string>, std::pair<double, double>> proj;
  {
    std::ifstream in(session_ + "/truth/projections.csv");
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::stringstream ss(line);
      std::string f, c, l, u, v, vis;
      std::getline(ss, f, ',');
      std::getline(ss, c, ',');
      std::getline(ss, l, ',');
      std::getline(ss, u, ',');
      std::getline(ss, v, ',');
      proj[{std::stoi(f), c, l}] = {std::stod(u), std::stod(v)};
    }
  }
  long matched = 0, close = 0;
  for (const auto& o : obs) {
    const auto it =
        proj.find({o.frame, rig.camera(o.camera).name(), got.marker_names()[o.landmark]});
    ASSERT_NE(it, proj.end());
    ++matched;
    const double e = std::hypot(o.pixel.x() - it->second.first, o.pixel.y() - it->second.second);
    close += e < 1.0 ? 1 : 0;
  }
  EXPECT_GT(close, 0.9 * matched);

  const nlohmann::json j = nlohmann::json::parse(kt::ReadFileToString(report));
  EXPECT_EQ(j["frames"], got.num_frames());
  EXPECT_EQ(j["cameras"].size(), 3u);
  EXPECT_GT(j["valid_fraction"].get<double>(), 0.0);
  EXPECT_LT(j["median_rms_px"].get<double>(), 0.5);
}

// The session's time_offset_ms of a camera is applied: that camera's detections are re-timed
// along each tag's track (its pixels change, the others' do not), and the report counts the
// detections dropped at the ends of tracks.
TEST_F(ReconstructCli, SessionTimeOffsetRetimesThatCamera) {
  kt::Session s = kt::ReadSessionToml(session_ + "/session.toml");
  s.cameras[1].time_offset_s = 0.004;
  const std::string late = session_ + "/session_late.toml";
  kt::WriteSessionToml(s, late);
  auto run = [&](const std::string& session, const std::string& stem) {
    const auto r = RunKinetrace("reconstruct --session " + Quote(session) + " --out " +
                                Quote(dir_->file(stem + ".c3d")) + " --report " +
                                Quote(dir_->file(stem + ".json")) + " --threads 2 --quiet");
    EXPECT_EQ(r.exit_code, 0) << r.all;
    return nlohmann::json::parse(kt::ReadFileToString(dir_->file(stem + ".json")));
  };
  const nlohmann::json a = run(session_ + "/session.toml", "sync");
  const nlohmann::json b = run(late, "late");
  EXPECT_EQ(a["retime_dropped_detections"].get<long>(), 0);
  EXPECT_GT(b["retime_dropped_detections"].get<long>(), 0);
  const kt::Rig rig = kt::ReadCalibrationToml(session_ + "/calibration_claimed.toml");
  const auto names = kt::ReadMarkerFile(dir_->file("sync.c3d")).data.marker_names();
  const auto oa =
      kt::reconstruct::ReadObservationTable(dir_->file("sync_residuals.csv"), names, rig);
  const auto ob =
      kt::reconstruct::ReadObservationTable(dir_->file("late_residuals.csv"), names, rig);
  std::map<std::tuple<int, int, int>, Eigen::Vector2d> pa;
  for (const auto& o : oa) pa[{o.frame, o.landmark, o.camera}] = o.pixel;
  long same_other = 0, other = 0, moved_late = 0, late_n = 0;
  for (const auto& o : ob) {
    const auto it = pa.find({o.frame, o.landmark, o.camera});
    if (it == pa.end()) continue;
    const double d = (o.pixel - it->second).norm();
    if (o.camera == 1) {
      ++late_n;
      moved_late += d > 1e-9 ? 1 : 0;
    } else {
      ++other;
      same_other += d == 0.0 ? 1 : 0;
    }
  }
  ASSERT_GT(late_n, 20);
  EXPECT_EQ(same_other, other);
  EXPECT_GT(moved_late, late_n / 2);  // the moving tags (the subject walks in place)

  // The same instants as timestamps (a CSV column time_s, one row per trial frame): camera 1's
  // frame k at k / fps + 4 ms gives the pixels of the time offset (to rounding).
  const int frames = a["frames"].get<int>();
  std::string csv = "frame,time_s\n";
  for (int k = 0; k < frames; ++k) {
    char line[64];
    std::snprintf(line, sizeof(line), "%d,%.17g\n", k, k / s.fps + 0.004);
    csv += line;
  }
  kt::WriteFileAtomically(session_ + "/cam_1_times.csv", csv);
  kt::Session st = kt::ReadSessionToml(session_ + "/session.toml");
  st.cameras[1].timestamps = session_ + "/cam_1_times.csv";
  kt::WriteSessionToml(st, session_ + "/session_times.toml");
  ASSERT_EQ(kt::ReadSessionToml(session_ + "/session_times.toml").cameras[1].timestamps,
            st.cameras[1].timestamps);
  const nlohmann::json c = run(session_ + "/session_times.toml", "times");
  EXPECT_EQ(c["retime_dropped_detections"].get<long>(), b["retime_dropped_detections"].get<long>());
  const auto oc =
      kt::reconstruct::ReadObservationTable(dir_->file("times_residuals.csv"), names, rig);
  ASSERT_EQ(oc.size(), ob.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < oc.size(); ++i) {
    ASSERT_EQ(oc[i].frame, ob[i].frame);
    ASSERT_EQ(oc[i].camera, ob[i].camera);
    worst = std::max(worst, (oc[i].pixel - ob[i].pixel).norm());
  }
  EXPECT_LT(worst, 1e-6);

  // A timestamp file with a row short names the file; nothing is written.
  kt::WriteFileAtomically(session_ + "/cam_1_times.csv",
                          csv.substr(0, csv.rfind('\n', csv.size() - 2) + 1));
  const std::string out = dir_->file("short.c3d");
  const auto bad = RunKinetrace("reconstruct --session " + Quote(session_ + "/session_times.toml") +
                                " --out " + Quote(out) + " --quiet");
  EXPECT_EQ(bad.exit_code, 3) << bad.all;
  EXPECT_NE(bad.all.find("cam_1_times.csv"), std::string::npos) << bad.all;
  EXPECT_NE(bad.all.find("timestamps for the"), std::string::npos) << bad.all;
  EXPECT_FALSE(fs::exists(out));
  // Epoch seconds are another clock: an error saying what the times must be.
  std::string epoch = "time_s\n";
  for (int k = 0; k < frames; ++k) epoch += std::to_string(1.7e9 + k / s.fps) + "\n";
  kt::WriteFileAtomically(session_ + "/cam_1_times.csv", epoch);
  const auto clock =
      RunKinetrace("reconstruct --session " + Quote(session_ + "/session_times.toml") + " --out " +
                   Quote(out) + " --quiet");
  EXPECT_EQ(clock.exit_code, 3) << clock.all;
  EXPECT_NE(clock.all.find("seconds on the reference clock"), std::string::npos) << clock.all;
  EXPECT_FALSE(fs::exists(out));
}

// The session's marker map as a marker-map file (in millimetres).
std::string WriteMarkerMap(const kt::Session& s, const std::string& path) {
  std::string map = "length_unit = \"mm\"\n[markers]\nfamily = \"tag36h11\"\ntag_size = " +
                    std::to_string(1000.0 * s.tag_size_m) +
                    "\nlandmarks = \"centre+corners\"\ntags = [\n";
  for (const kt::SessionTag& t : s.tags) {
    map += "  { id = " + std::to_string(t.id) + ", segment = \"" + t.segment + "\" },\n";
  }
  map += "]\n";
  kt::WriteFileAtomically(path, map);
  return path;
}

TEST_F(ReconstructCli, CalibrationFootageAndMarkerMapFormMatchesTheSessionForm) {
  const kt::Session s = kt::ReadSessionToml(session_ + "/session.toml");
  const std::string map_file = WriteMarkerMap(s, dir_->file("map.toml"));
  std::string footage;
  for (const kt::SessionCamera& c : s.cameras) footage += " " + Quote(c.trial);
  const std::string a = dir_->file("a.c3d"), b = dir_->file("b.c3d");
  auto r = RunKinetrace("reconstruct --calibration " +
                        Quote(session_ + "/calibration_claimed.toml") + " --footage" + footage +
                        " --markers " + Quote(map_file) + " --out " + Quote(a) + " --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  r = RunKinetrace("reconstruct --session " + Quote(session_ + "/session.toml") + " --out " +
                   Quote(b) + " --threads 1 --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.all;
  // Same data whatever the form and the thread count.
  EXPECT_EQ(kt::ReadFileToString(a), kt::ReadFileToString(b));
}

TEST_F(ReconstructCli, BadInputIsAClearErrorAndWritesNothing) {
  const std::string out = dir_->file("bad/landmarks.c3d");
  // Fewer footage files than cameras.
  auto r =
      RunKinetrace("reconstruct --calibration " + Quote(session_ + "/calibration_claimed.toml") +
                   " --footage " + Quote(session_ + "/trial/cam_0.mkv") + " --markers " +
                   Quote(WriteMarkerMap(kt::ReadSessionToml(session_ + "/session.toml"),
                                        dir_->file("map1.toml"))) +
                   " --out " + Quote(out));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.all.find("1 cameras"), std::string::npos) << r.all;
  // A marker map that is not one.
  const std::string bad_map = dir_->file("bad_map.toml");
  kt::WriteFileAtomically(bad_map, "[markers]\ntag_size = 0.05\ntags = [ { id = 1 } ]\n");
  std::string footage;
  for (int i = 0; i < 3; ++i)
    footage += " " + Quote(session_ + "/trial/cam_" + std::to_string(i) + ".mkv");
  r = RunKinetrace("reconstruct --calibration " + Quote(session_ + "/calibration_claimed.toml") +
                   " --footage" + footage + " --markers " + Quote(bad_map) + " --out " +
                   Quote(out));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.all.find("bad_map.toml"), std::string::npos) << r.all;
  EXPECT_NE(r.all.find("id and segment"), std::string::npos) << r.all;
  // Footage that does not exist names the file.
  r = RunKinetrace("reconstruct --calibration " + Quote(session_ + "/calibration_claimed.toml") +
                   " --footage " + Quote(dir_->file("none0.mkv")) + " " +
                   Quote(dir_->file("none1.mkv")) + " " + Quote(dir_->file("none2.mkv")) +
                   " --markers " +
                   Quote(WriteMarkerMap(kt::ReadSessionToml(session_ + "/session.toml"),
                                        dir_->file("map2.toml"))) +
                   " --fps 60 --out " + Quote(out));
  EXPECT_NE(r.all.find("none0.mkv"), std::string::npos) << r.all;
  EXPECT_NE(r.exit_code, 0);
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
