// Corner accuracy on tags bent round a limb, against the exact bent corners.
//
// Renders single tag36h11 tags wrapped round cylinders (synthetic::PlanarObject::bend) of several
// radii through a 1280×720 pinhole camera (f = 1100 px), 60 views per radius with random
// orientation (yaw ±50°, pitch ±40°, any roll, any bend axis) and place, with blur σ 0.8 px and
// noise 2 DN, and compares three corner estimates with the projections of the true bent corners:
// libapriltag's (with kinetrace's edge refinement: what a user of libapriltag gets), the
// whole-pattern fit as a flat tag, and the fit with the tag's bend (fit_bend, the camera given).
// Per radius it prints the tags found by libapriltag, the fits accepted, the RMS and worst corner
// error and the mean time per tag.
//
// Usage: kt_bent_tag_table [tag_size_m distance_m]   (defaults 0.06 2.5)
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

struct Score {
  int tags = 0, fitted = 0;
  double sum2 = 0.0, worst = 0.0, seconds = 0.0;

  void Add(const std::array<Eigen::Vector2d, 4>& c, const std::array<Eigen::Vector2d, 4>& truth) {
    ++fitted;
    for (int k = 0; k < 4; ++k) {
      const double e = (c[k] - truth[k]).norm();
      sum2 += e * e;
      worst = std::max(worst, e);
    }
  }
  // Time per view: libapriltag's is its detection of the whole image, a fit's is per tag.
  void Print(const char* name) const {
    std::printf("  %-22s %3d of %3d  RMS %6.3f px  worst %6.3f px  %8.1f µs per view\n", name,
                fitted, tags, fitted > 0 ? std::sqrt(sum2 / (4 * fitted)) : 0.0, worst,
                tags > 0 ? 1e6 * seconds / tags : 0.0);
  }
};

}  // namespace

int main(int argc, char** argv) {
  const double size = argc > 1 ? std::atof(argv[1]) : 0.06;
  const double dist = argc > 2 ? std::atof(argv[2]) : 2.5;
  if (!(size > 0.0) || !(dist > 0.2)) {
    std::fprintf(stderr, "usage: kt_bent_tag_table [tag_size_m > 0] [distance_m > 0.2]\n");
    return 2;
  }
  const kt::Camera cam = kt::bench::TableCamera();
  const kt::synthetic::Renderer renderer(cam, 1);
  const kt::vision::AprilTagDetector detector("tag36h11", kt::bench::TableDetectorOptions());
  const kt::vision::TagTemplateRefiner flat("tag36h11");
  kt::vision::TemplateRefineOptions bo;
  bo.fit_bend = true;
  bo.camera_fx = bo.camera_fy = cam.fx();
  bo.camera_cx = cam.cx();
  bo.camera_cy = cam.cy();
  const kt::vision::TagTemplateRefiner bent("tag36h11", bo);
  std::printf("tags of %.0f mm at %.1f m (%.0f px across), 60 views per radius\n", 1e3 * size, dist,
              cam.fx() * size / dist);
  for (const double radius : {0.0, 0.3, 0.2, 0.15, 0.1, 0.08, 0.06}) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    Score lib, as_flat, with_bend;
    int views = 0;
    for (int k = 0; k < 60; ++k) {
      const Eigen::Matrix3d R = kt::bench::RandomTagRotation([&] { return U(rng); });
      const double axis = 3.14159265358979323846 * U(rng);
      const Eigen::Vector3d t(0.4 * U(rng), 0.25 * U(rng), dist);
      const int id = 5 + k;
      kt::synthetic::PlanarObject o =
          kt::synthetic::MakeTagObject(kt::synthetic::MakeTagPattern("tag36h11", id), size, R, t);
      if (radius > 0.0) {
        o.bend.radius_m = radius;
        o.bend.axis = Eigen::Vector2d(std::cos(axis), std::sin(axis));
        try {
          kt::synthetic::ValidateObject(o);
        } catch (const std::exception&) {
          continue;  // bent more than a quarter turn
        }
      }
      kt::synthetic::RenderOptions ro;
      ro.supersampling = 6;
      ro.blur_sigma_px = 0.8;
      ro.noise_sigma_dn = 2.0;
      ro.seed = static_cast<std::uint64_t>(k);
      const kt::synthetic::GrayImage img = renderer.Render({o}, ro);
      std::array<Eigen::Vector2d, 4> truth;
      const double h = 0.5 * size, x[4] = {-h, h, h, -h}, y[4] = {-h, -h, h, h};
      for (int c = 0; c < 4; ++c) {
        truth[c] = *cam.Project(kt::synthetic::WorldSurfacePoint(o, x[c], y[c]));
      }
      ++views;
      auto t0 = std::chrono::steady_clock::now();
      const auto dets = detector.Detect(img.pixels.data(), img.width, img.height, img.width);
      lib.seconds += kt::bench::Since(t0);
      for (const auto& det : dets) {
        if (det.id != id) continue;
        lib.Add(det.corners, truth);
        auto c = det.corners;
        t0 = std::chrono::steady_clock::now();
        const bool f = flat.RefineDetection(img.pixels.data(), img.width, img.height, img.width, id,
                                            &c) == TemplateFitOutcome::kFitted;
        as_flat.seconds += kt::bench::Since(t0);
        if (f) as_flat.Add(c, truth);
        c = det.corners;
        t0 = std::chrono::steady_clock::now();
        const bool b = bent.RefineDetection(img.pixels.data(), img.width, img.height, img.width, id,
                                            &c) == TemplateFitOutcome::kFitted;
        with_bend.seconds += kt::bench::Since(t0);
        if (b) with_bend.Add(c, truth);
        break;
      }
    }
    lib.tags = as_flat.tags = with_bend.tags = views;
    std::printf("radius %s:\n", radius > 0.0 ? (std::to_string(radius) + " m").c_str() : "flat");
    lib.Print("libapriltag + edges");
    as_flat.Print("pattern fit, flat");
    with_bend.Print("pattern fit, bent");
  }
  return 0;
}
