// AprilGrid corner accuracy against the exact projections, by board distance and obliquity.
//
// Renders the default synth board (calib::Board from synthetic::DefaultSynthBoard, 6 × 5 tags of
// 11 cm) through a 1280×720 camera like the synth rig's (62° horizontal field of view, k1 −0.22,
// k2 0.06) with the synth render settings (4×4 supersampling, blur σ 0.8 px, noise 2 DN), detects
// it with each corner refinement and compares every corner with the projection of its true board
// position. Per configuration it prints the corners found, the mean error (x, y), the mean error
// along the tag's outward diagonal at that corner ("out": > 0 = tags detected too large; a bias
// common to all four corners of a tag scales the board and so shifts the camera's distance) and
// the RMS error norm.
//
// Usage: kt_board_corner_table [supersampling blur_px noise_dn]
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <string>
#include <vector>

#include "kinetrace/calib/board.h"
#include "kinetrace/calib/calibrate_footage.h"
#include "kinetrace/calib/detection.h"
#include "kinetrace/core/camera.h"
#include "kinetrace/synthetic/board_texture.h"
#include "kinetrace/synthetic/render.h"
#include "kinetrace/synthetic/session_writer.h"

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Errors {
  int n = 0, large = 0;
  double ex = 0, ey = 0, out = 0, sq = 0, max = 0;
  void Add(const Errors& o) {
    n += o.n;
    large += o.large;
    max = std::max(max, o.max);
    ex += o.ex;
    ey += o.ey;
    out += o.out;
    sq += o.sq;
  }
};

// Corner errors of one detection against the truth (corner id → true pixel).
Errors Compare(const kt::calib::BoardObservation& obs,
               const std::map<int, Eigen::Vector2d>& truth) {
  Errors e;
  for (std::size_t i = 0; i < obs.corner_ids.size(); ++i) {
    const int id = obs.corner_ids[i];
    const auto it = truth.find(id);
    if (it == truth.end()) continue;
    // The tag's centre from its four true corners gives the outward direction at this corner.
    Eigen::Vector2d centre = Eigen::Vector2d::Zero();
    int known = 0;
    for (int k = 0; k < 4; ++k) {
      const auto c = truth.find(4 * (id / 4) + k);
      if (c == truth.end()) continue;
      centre += c->second;
      ++known;
    }
    const Eigen::Vector2d d = obs.pixels[i] - it->second;
    ++e.n;
    e.ex += d.x();
    e.ey += d.y();
    e.sq += d.squaredNorm();
    e.max = std::max(e.max, d.norm());
    if (d.norm() > 0.2) {
      ++e.large;
      if (std::getenv("KT_TABLE_VERBOSE") != nullptr) {
        std::printf("    corner %d: error (%+.3f, %+.3f) px at (%.1f, %.1f)\n", id, d.x(), d.y(),
                    it->second.x(), it->second.y());
      }
    }
    if (known == 4) e.out += d.dot((it->second - 0.25 * centre).normalized());
  }
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  kt::synthetic::RenderOptions render = kt::synthetic::DefaultSynthRender();
  if (argc >= 4) {
    render.supersampling = std::atoi(argv[1]);
    render.blur_sigma_px = std::atof(argv[2]);
    render.noise_sigma_dn = std::atof(argv[3]);
  }
  // A fifth argument "pinhole" renders without lens distortion.
  const bool pinhole = argc >= 5 && std::string(argv[4]) == "pinhole";
  const char* only = std::getenv("KT_TABLE_METHOD");  // run only the method of this index
  const kt::calib::Board board = kt::synthetic::DefaultSynthBoard();
  const double f = 640.0 / std::tan(31.0 * kPi / 180.0);
  const kt::Camera cam("cam", 1280, 720, f, f, 641.5, 358.0, 0.0,
                       kt::DistortionModel::kRadialTangential,
                       pinhole ? std::vector<double>{0.0, 0.0, 0.0, 0.0, 0.0}
                               : std::vector<double>{-0.22, 0.06, 0.0006, -0.0004, 0.0},
                       Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  const kt::synthetic::Renderer renderer(cam, 2);
  render.threads = 2;

  struct Method {
    const char* name;
    kt::calib::DetectionOptions options;
  };
  std::vector<Method> methods;
  {
    kt::calib::DetectionOptions o;
    o.apriltag_corner_subpix = true;
    methods.push_back({"cornerSubPix at the X-junctions (the calibration default before)", o});
  }
  {
    kt::calib::DetectionOptions o;
    methods.push_back({"edge-line fit (RefineTagCorners)", o});
  }
  {
    methods.push_back({"cornerSubPix + whole-tag template fit (CalibrationDetectionDefaults)",
                       kt::calib::CalibrationDetectionDefaults()});
  }

  const double distances[] = {1.6, 2.6, 4.5};
  const double tilts[] = {0.0, 20.0, 40.0, 55.0, 65.0};
  // Image positions of the board centre: the centre and towards a corner (stronger distortion).
  const Eigen::Vector2d places[] = {{641.5, 358.0}, {900.0, 230.0}};
  const int seeds = 3;
  std::printf("render: supersampling %d, blur %.2f px, noise %.1f DN\n", render.supersampling,
              render.blur_sigma_px, render.noise_sigma_dn);
  for (std::size_t mi = 0; mi < methods.size(); ++mi) {
    const Method& m = methods[mi];
    if (only != nullptr && std::atoi(only) != static_cast<int>(mi)) continue;
    std::printf("\n%s\n", m.name);
    std::printf("%8s %6s %6s %8s %8s %8s %8s\n", "dist m", "tilt", "views", "corners", "mean x",
                "mean y", "out");
    std::printf("%s\n", "  (columns: mean errors and RMS in px; tag edge in px)");
    Errors all;
    double detect_cpu_s = 0.0;
    int detections = 0;
    for (double dist : distances) {
      for (double tilt : tilts) {
        Errors sum;
        int views = 0;
        double edge_px = 0.0;
        for (const Eigen::Vector2d& place : places) {
          for (int s = 0; s < seeds; ++s) {
            // Tilt about an in-plane axis 30° from the board's x axis, plus a small roll, the
            // sign alternating with the seed.
            const double sign = (s % 2 == 0) ? 1.0 : -1.0;
            const Eigen::Vector3d axis(std::cos(kPi / 6), std::sin(kPi / 6), 0.0);
            const Eigen::Matrix3d R =
                (Eigen::AngleAxisd(sign * tilt * kPi / 180.0, axis) *
                 Eigen::AngleAxisd(0.1 * sign + 0.05 * s, Eigen::Vector3d::UnitZ()))
                    .toRotationMatrix();
            const auto ray = renderer.Undistort(place.x(), place.y());
            const Eigen::Vector3d centre = dist * Eigen::Vector3d(ray->x(), ray->y(), 1.0);
            const Eigen::Vector3d t =
                centre - R * Eigen::Vector3d(0.5 * board.Width(), 0.5 * board.Height(), 0.0);
            std::map<int, Eigen::Vector2d> truth;
            bool inside = true;
            for (const kt::calib::Board::Corner& c : board.Corners()) {
              const auto p = cam.Project(R * c.position + t);
              if (!p || p->x() < 8 || p->y() < 8 || p->x() > 1271 || p->y() > 711) {
                inside = false;
                continue;
              }
              truth[c.id] = *p;
            }
            if (!inside) continue;
            edge_px += (truth[1] - truth[0]).norm();
            kt::synthetic::RenderOptions ro = render;
            ro.seed = 1000 * s + static_cast<std::uint64_t>(10 * tilt + dist);
            const kt::synthetic::GrayImage img =
                renderer.Render({kt::synthetic::MakeBoardObject(board, R, t)}, ro);
            const std::clock_t c0 = std::clock();
            const auto obs = kt::calib::DetectBoard(board, img.pixels.data(), img.width, img.height,
                                                    img.width, m.options);
            detect_cpu_s += static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
            ++detections;
            ++views;
            if (obs) sum.Add(Compare(*obs, truth));
          }
        }
        if (views == 0) continue;
        all.Add(sum);
        const double n = std::max(1, sum.n);
        std::printf(
            "%8.1f %6.0f %6d %8d %+8.4f %+8.4f %+8.4f  RMS %.4f  max %.3f  >0.2px %3d  edge %.0f "
            "px\n",
            dist, tilt, views, sum.n, sum.ex / n, sum.ey / n, sum.out / n, std::sqrt(sum.sq / n),
            sum.max, sum.large, edge_px / views);
      }
    }
    const double n = std::max(1, all.n);
    std::printf("%8s %6s %6s %8d %+8.4f %+8.4f %+8.4f  RMS %.4f  max %.3f  >0.2px %3d\n", "all", "",
                "", all.n, all.ex / n, all.ey / n, all.out / n, std::sqrt(all.sq / n), all.max,
                all.large);
    std::printf("detection CPU time %.1f ms per image (%d images)\n",
                1000.0 * detect_cpu_s / std::max(1, detections), detections);
  }
  return 0;
}
