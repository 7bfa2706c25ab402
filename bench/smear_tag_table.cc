// Corner accuracy on tags smeared by their motion during the exposure, against the exact corners
// at the exposure's middle.
//
// Renders single tag36h11 tags through a 1280×720 pinhole camera (f = 1100 px), 60 views per
// smear length with random orientation (yaw ±50°, pitch ±40°, any roll) and place, moving
// parallel to the image plane in a random direction so that their image travels the smear length
// during the exposure (rendered as the mean of sub-exposures 0.2 px apart: a continuous smear),
// with blur σ 0.7 px and noise 2 DN. Each tag's pattern fit starts from its true corners moved by
// up to ±0.5 px (a tracker's prediction) and is run three ways: without a motion (the isotropic
// fit), with the track's motion per frame as a camera exposing a quarter of the frame interval
// would give it (4 × the smear: the webcam's 8 ms at 30 fps), and with the smear itself as the
// motion (exposure = frame interval). libapriltag's own corners (with kinetrace's edge refinement)
// for comparison. Per smear length: tags found or fits accepted, RMS and worst corner error, mean
// fitted smear, mean time per view.
//
// Usage: kt_smear_tag_table [tag_size_m distance_m [sub_exposures]]   (defaults 0.06 2.5 0; a
// number of sub-exposures renders the smear as that many copies, as synth's presets do (5))
#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "kinetrace/core/camera.h"
#include "kinetrace/synthetic/planar_object.h"
#include "kinetrace/synthetic/render.h"
#include "kinetrace/synthetic/tag_texture.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/tag_template_refine.h"
#include "single_tag_views.h"

namespace {

using kt::vision::TemplateFitOutcome;
using Quad = std::array<Eigen::Vector2d, 4>;

struct Score {
  int tags = 0, fitted = 0;
  double sum2 = 0.0, worst = 0.0, seconds = 0.0, smear = 0.0;

  void Add(const Quad& c, const Quad& truth, double smear_px = 0.0) {
    ++fitted;
    smear += smear_px;
    for (int k = 0; k < 4; ++k) {
      const double e = (c[k] - truth[k]).norm();
      sum2 += e * e;
      worst = std::max(worst, e);
    }
  }
  void Print(const char* name) const {
    std::printf(
        "  %-26s %3d of %3d  RMS %6.3f px  worst %6.3f px  smear %5.2f px  %8.1f µs per view\n",
        name, fitted, tags, fitted > 0 ? std::sqrt(sum2 / (4 * fitted)) : 0.0, worst,
        fitted > 0 ? smear / fitted : 0.0, tags > 0 ? 1e6 * seconds / tags : 0.0);
  }
};

}  // namespace

int main(int argc, char** argv) {
  const double size = argc > 1 ? std::atof(argv[1]) : 0.06;
  const double dist = argc > 2 ? std::atof(argv[2]) : 2.5;
  const int sub_exposures = argc > 3 ? std::atoi(argv[3]) : 0;
  if (!(size > 0.0) || !(dist > 0.2) || sub_exposures < 0 || sub_exposures > 64) {
    std::fprintf(stderr,
                 "usage: kt_smear_tag_table [tag_size_m > 0] [distance_m > 0.2] "
                 "[sub_exposures 0-64, 0 = 0.2 px apart]\n");
    return 2;
  }
  const kt::Camera cam = kt::bench::TableCamera();
  const kt::synthetic::Renderer renderer(cam, 1);
  const kt::vision::AprilTagDetector detector("tag36h11", kt::bench::TableDetectorOptions());
  const kt::vision::TagTemplateRefiner refiner("tag36h11");
  std::printf("tags of %.0f mm at %.1f m (%.0f px across), 60 views per smear length\n", 1e3 * size,
              dist, cam.fx() * size / dist);
  for (const double smear : {0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0}) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    Score lib, iso, quarter, full;
    for (int k = 0; k < 60; ++k) {
      const Eigen::Matrix3d R = kt::bench::RandomTagRotation([&] { return U(rng); });
      const Eigen::Vector3d t(0.4 * U(rng), 0.25 * U(rng), dist);
      const double heading = 3.14159265358979323846 * U(rng);
      // The tag's travel over the exposure (m), parallel to the image plane.
      const Eigen::Vector3d travel =
          smear * dist / cam.fx() * Eigen::Vector3d(std::cos(heading), std::sin(heading), 0.0);
      const int id = 5 + k;
      const kt::synthetic::TagPattern pattern = kt::synthetic::MakeTagPattern("tag36h11", id);
      const int subs =
          sub_exposures > 0 ? sub_exposures : 1 + static_cast<int>(std::ceil(smear / 0.2));
      std::vector<std::vector<kt::synthetic::PlanarObject>> exposures;
      for (int s = 0; s < subs; ++s) {
        const double f = (s + 0.5) / subs - 0.5;
        exposures.push_back({kt::synthetic::MakeTagObject(pattern, size, R, t + f * travel)});
      }
      kt::synthetic::RenderOptions ro;
      ro.supersampling = 4;
      ro.blur_sigma_px = 0.7;
      ro.noise_sigma_dn = 2.0;
      ro.seed = static_cast<std::uint64_t>(k);
      const kt::synthetic::GrayImage img = renderer.RenderMotionBlurred(exposures, ro);
      Quad truth;
      const auto world = kt::synthetic::TagCornersWorld(size, R, t);
      for (int c = 0; c < 4; ++c) truth[c] = *cam.Project(world[c]);
      const Eigen::Vector2d image_smear =
          smear * Eigen::Vector2d(std::cos(heading), std::sin(heading));
      lib.tags = iso.tags = quarter.tags = full.tags = k + 1;
      auto t0 = std::chrono::steady_clock::now();
      const auto dets = detector.Detect(img.pixels.data(), img.width, img.height, img.width);
      lib.seconds += kt::bench::Since(t0);
      for (const auto& det : dets) {
        if (det.id == id) lib.Add(det.corners, truth);
      }
      Quad start = truth;
      for (auto& p : start) p += 0.5 * Eigen::Vector2d(U(rng), U(rng));
      const auto run = [&](Score* score, const kt::vision::TagFitHint* motion) {
        Quad c = start;
        kt::vision::TemplateRefineStats st;
        const auto t1 = std::chrono::steady_clock::now();
        const bool ok = refiner.RefineDetection(img.pixels.data(), img.width, img.height, img.width,
                                                id, &c, &st, motion) == TemplateFitOutcome::kFitted;
        score->seconds += kt::bench::Since(t1);
        if (ok) score->Add(c, truth, st.smear_px.norm());
      };
      run(&iso, nullptr);
      kt::vision::TagFitHint per_frame_quarter, per_frame_full;
      per_frame_quarter.motion_px = 4.0 * image_smear;
      per_frame_full.motion_px = image_smear;
      run(&quarter, &per_frame_quarter);
      run(&full, &per_frame_full);
    }
    std::printf("smear %.0f px:\n", smear);
    lib.Print("libapriltag + edges");
    iso.Print("fit, no motion");
    quarter.Print("fit, motion 4 × smear");
    full.Print("fit, motion = smear");
  }
  return 0;
}
