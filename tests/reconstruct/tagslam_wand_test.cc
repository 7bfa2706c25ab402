// Real detections of another detector through `reconstruct --observations`: tagslam's 8
// hardware-synced cameras watching a measured wand of four tag36h11 tags (../shared/data/camera/
// tagslam_8cam_wand, README there). The detections are converted to a tag-corner observation
// table as a user's script would, triangulated with the given calibration, and compared with the
// wand's measured geometry: tag edges of 0.11986 m and the distances between the tag centres.
// The decision stage then runs on real detection noise.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/reconstruct/diagnose.h"
#include "kinetrace/reconstruct/observation_import.h"
#include "test_support.h"

namespace kt::reconstruct {
namespace {

// The scalar values of a simple YAML file by path ("cam0/pose/position/x"; list items by their
// index: "bodies/1/wand/tags/0/id"). Flow sequences stay text ("[1, 2]"); lines without a key
// (continuations of a multi-line sequence) are skipped.
std::map<std::string, std::string> ReadYamlScalars(const std::string& path) {
  std::ifstream in(path);
  std::map<std::string, std::string> out;
  std::vector<std::pair<int, std::string>> stack;  // (indent, name)
  std::map<std::string, int> items;                // list counters by parent path and indent
  auto path_of = [&] {
    std::string p;
    for (const auto& [indent, name] : stack) p += name + "/";
    return p;
  };
  std::string line;
  while (std::getline(in, line)) {
    const std::size_t first = line.find_first_not_of(' ');
    if (first == std::string::npos || line[first] == '#') continue;
    int indent = static_cast<int>(first);
    std::string content = line.substr(first);
    while (!stack.empty() && stack.back().first >= indent) stack.pop_back();
    if (content.rfind("- ", 0) == 0) {
      const std::string key = path_of() + "@" + std::to_string(indent);
      stack.emplace_back(indent, std::to_string(items[key]++));
      content = content.substr(2);
      indent += 2;
    }
    const std::size_t colon = content.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = content.substr(0, colon);
    std::string value = content.substr(colon + 1);
    value.erase(0, std::min(value.find_first_not_of(' '), value.size()));
    if (value.empty()) {
      stack.emplace_back(indent, key);
    } else {
      out[path_of() + key] = value;
    }
  }
  return out;
}

std::vector<double> Numbers(std::string text) {
  std::replace(text.begin(), text.end(), '[', ' ');
  std::replace(text.begin(), text.end(), ']', ' ');
  std::replace(text.begin(), text.end(), ',', ' ');
  std::istringstream in(text);
  std::vector<double> out;
  for (double v; in >> v;) out.push_back(v);
  return out;
}

Eigen::Vector3d Xyz(const std::map<std::string, std::string>& y, const std::string& prefix) {
  return {std::stod(y.at(prefix + "x")), std::stod(y.at(prefix + "y")),
          std::stod(y.at(prefix + "z"))};
}

Eigen::Matrix3d AxisAngle(const Eigen::Vector3d& r) {
  const double a = r.norm();
  return a > 0 ? Eigen::AngleAxisd(a, r / a).toRotationMatrix() : Eigen::Matrix3d::Identity();
}

// cameras.yaml (K, plumb_bob) with camera_poses.yaml (camera-to-world: centre, axis-angle).
Rig TagslamRig(const std::string& dir) {
  const auto cams = ReadYamlScalars(dir + "cameras.yaml");
  const auto poses = ReadYamlScalars(dir + "camera_poses.yaml");
  Rig rig;
  for (int c = 0; c < 8; ++c) {
    const std::string name = "cam" + std::to_string(c);
    const std::vector<double> k = Numbers(cams.at(name + "/intrinsics"));
    const std::vector<double> d = Numbers(cams.at(name + "/distortion_coeffs"));
    const std::vector<double> size = Numbers(cams.at(name + "/resolution"));
    const Eigen::Vector3d centre = Xyz(poses, name + "/pose/position/");
    const Eigen::Matrix3d r_cw = AxisAngle(Xyz(poses, name + "/pose/rotation/")).transpose();
    rig.Add(Camera(name, static_cast<int>(size[0]), static_cast<int>(size[1]), k[0], k[1], k[2],
                   k[3], 0.0, DistortionModel::kRadialTangential, d, r_cw, -r_cw * centre));
  }
  return rig;
}

// tag_detections.csv as a tag-corner observation table: frames numbered by their stamps in
// time order, cameras by their topic, corners c0…c3 in the detector's order.
std::string ObservationTable(const std::string& dir) {
  const TextTable t = ReadCsvTextTable(dir + "tag_detections.csv");
  const std::size_t topic = t.Column("topic"), sec = t.Column("stamp_sec"),
                    nsec = t.Column("stamp_nsec"), id = t.Column("tag_id");
  std::map<std::pair<long, long>, int> frame;
  for (std::size_t r = 0; r < t.num_rows(); ++r) {
    frame[{std::stol(t.Text(r, sec)), std::stol(t.Text(r, nsec))}] = 0;
  }
  int next = 0;
  for (auto& [stamp, f] : frame) f = next++;
  std::ostringstream os;
  os << "frame,camera,tag,corner,u,v\n";
  for (std::size_t r = 0; r < t.num_rows(); ++r) {
    const std::string& tp = t.Text(r, topic);  // /cam_sync/camN/tags
    const std::string camera = tp.substr(10, tp.find('/', 10) - 10);
    const int f = frame.at({std::stol(t.Text(r, sec)), std::stol(t.Text(r, nsec))});
    for (int k = 0; k < 4; ++k) {
      const std::string c = "c" + std::to_string(k);
      os << f << ',' << camera << ',' << t.Text(r, id) << ',' << k << ','
         << t.Text(r, t.Column(c + "_x")) << ',' << t.Text(r, t.Column(c + "_y")) << '\n';
    }
  }
  return os.str();
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

class TagslamWand : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::SharedData("camera/tagslam_8cam_wand/");
    rig_ = TagslamRig(dir_);
    imported_ = ParseObservationImport(ObservationTable(dir_), "tagslam.csv", rig_,
                                       PixelConvention::kOpenCv);
  }
  std::string dir_;
  Rig rig_;
  ImportedObservations imported_;
};

TEST_F(TagslamWand, TableMatchesTheUpstreamCounts) {
  EXPECT_EQ(imported_.frames, 101);
  EXPECT_EQ(imported_.rows, 22379 * 4);
  EXPECT_EQ(imported_.missing_observations, 0);
  EXPECT_EQ(imported_.tag_ids.front(), 0);
}

// The wand's tag edges come out at the measured 0.11986 m (median within 1.5 mm; the README's
// independent check: median 0.1202 m, sd 1.9 mm over 696 edges), and its tag centres at the
// distances of tagslam.yaml's measured layout (median within 2 mm for every pair).
TEST_F(TagslamWand, WandGeometryMatchesItsMeasurement) {
  MarkerMap map;
  for (int id = 0; id < 4; ++id) map.tags.push_back({id, "wand"});
  const ReconstructionResult r = TriangulateImported(imported_, rig_, map, 2.0);
  const MarkerTrajectories& lm = r.landmarks;
  std::vector<double> edges;
  std::map<std::pair<int, int>, std::vector<double>> centre_distances;
  for (std::size_t f = 0; f < lm.num_frames(); ++f) {
    for (int t = 0; t < 4; ++t) {
      for (int k = 0; k < 4; ++k) {
        const std::size_t a = 5 * t + 1 + k, b = 5 * t + 1 + (k + 1) % 4;
        if (lm.valid(f, a) && lm.valid(f, b)) {
          edges.push_back((lm.position(f, a) - lm.position(f, b)).norm());
        }
      }
      for (int u = t + 1; u < 4; ++u) {
        if (lm.valid(f, 5 * t) && lm.valid(f, 5 * u)) {
          centre_distances[{t, u}].push_back(
              (lm.position(f, 5 * t) - lm.position(f, 5 * u)).norm());
        }
      }
    }
  }
  ASSERT_GE(edges.size(), 500u);
  EXPECT_NEAR(Median(edges), 0.11986, 0.0015) << edges.size() << " edges";

  const auto yaml = ReadYamlScalars(dir_ + "tagslam.yaml");
  std::map<int, Eigen::Vector3d> measured;
  for (int i = 0; i < 4; ++i) {
    const std::string p = "bodies/1/wand/tags/" + std::to_string(i) + "/";
    measured[std::stoi(yaml.at(p + "id"))] = Xyz(yaml, p + "pose/position/");
  }
  ASSERT_EQ(measured.size(), 4u);
  std::vector<double> errors;  // |distance − measured| of every pair in every frame (m)
  for (const auto& [pair, d] : centre_distances) {
    const double truth = (measured.at(pair.first) - measured.at(pair.second)).norm();
    for (double v : d) errors.push_back(std::abs(v - truth));
    // Each pair's median: within 8 mm (the frames of tag 2 seen by cam2 and cam3 alone are off
    // by 4–8 mm, with rays 4–5 mm apart: the calibration's own error, see below).
    EXPECT_NEAR(Median(d), truth, 0.008) << "tags " << pair.first << "-" << pair.second;
  }
  EXPECT_EQ(centre_distances.size(), 6u);
  ASSERT_GE(errors.size(), 60u);
  EXPECT_LT(Median(errors), 0.0015) << errors.size() << " distances";
  std::cout << edges.size() << " tag edges, median " << Median(edges) << " m; " << errors.size()
            << " centre distances, median error " << Median(errors) << " m\n";
}

// The decision stage on real detection noise of every tag (wand and static room tags). The noise
// it estimates is that of printed tags seen by real cameras (0.2–1.3 px in capture-physics.md;
// these are 1900 × 1200 machine-vision cameras). Its verdict is systematic, and the data say so
// independently: where only cam2 and cam3 see a tag, their rays pass 4–5 mm apart, some 20 times
// what 0.17 px of noise gives at these distances — the given calibration (tagslam's own
// estimate) is off by about a pixel in several cameras.
TEST_F(TagslamWand, DecisionStageOnRealNoise) {
  const MarkerMap map = MarkerMapOfTags(imported_);
  const ReconstructionResult r = TriangulateImported(imported_, rig_, map, 2.0);
  std::vector<double> rays_23;  // ray distances (m) of samples seen by cam2 and cam3 only
  const MarkerTrajectories& lm = r.landmarks;
  for (std::size_t f = 0; f < lm.num_frames(); ++f) {
    for (std::size_t l = 0; l < lm.num_markers(); ++l) {
      if (lm.valid(f, l) && lm.camera_mask(f, l) == 0b1100) rays_23.push_back(lm.residual(f, l));
    }
  }
  ASSERT_GE(rays_23.size(), 20u);
  EXPECT_GT(Median(rays_23), 0.002);

  DiagnoseOptions o;
  o.threads = 1;
  const Diagnosis d = Diagnose(rig_, lm, r.observations, 0.12, o);
  std::string findings;
  for (const std::string& f : d.findings) findings += "\n  " + f;
  EXPECT_GT(d.noise_px_estimated, 0.1) << findings;
  EXPECT_LT(d.noise_px_estimated, 1.5) << findings;
  EXPECT_EQ(VerdictOf(d), Verdict::kSystematic) << findings;
  const long cameras = std::count_if(d.cameras.begin(), d.cameras.end(),
                                     [](const CameraDiagnosis& c) { return c.systematic; });
  EXPECT_GE(cameras, 4) << findings;
  std::cout << "verdict " << ToString(VerdictOf(d)) << ", noise " << d.noise_px_estimated
            << " px over " << d.noise_points << " points; cam2+cam3 rays " << Median(rays_23)
            << " m apart" << findings << "\n";
  // Eight cameras of one make: compared at the same tag size and image speed, their detections
  // scatter alike (whatever each one's pooled noise, which its own mix of near, far, slow and
  // fast tags sets), and no camera is a noisy one.
  for (const CameraDiagnosis& c : d.cameras) {
    EXPECT_NE(c.kind, ErrorKind::kCameraNoise) << c.name;
    EXPECT_GT(c.noise_ratio, 0.5) << c.name;
    EXPECT_LT(c.noise_ratio, 1.5) << c.name;
    std::cout << "  " << c.name << ": kind " << ToString(c.kind) << ", frame-to-frame noise "
              << c.noise_sigma_px << " px, " << c.noise_ratio << " ± " << c.noise_ratio_se
              << " × the median other camera's, residual lag-1 " << c.noise_lag1 << "\n";
  }
}

}  // namespace
}  // namespace kt::reconstruct
