// Hand-built inputs for the unit tests of the decision stage's steps (reconstruct/src/
// diagnose_*.cc): a rig of pinhole cameras looking at the origin, landmarks at known positions,
// observations projected exactly, and a DiagnoseContext over them.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "../../reconstruct/src/diagnose_context.h"

namespace kt::reconstruct::steptest {

// A camera at `centre` looking at the origin (1000 px focal length, 1280×800 image).
inline Camera LookAtOrigin(const std::string& name, const Eigen::Vector3d& centre) {
  const Eigen::Vector3d z = (-centre).normalized();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitZ().cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x.transpose();
  r.row(1) = y.transpose();
  r.row(2) = z.transpose();
  return Camera(name, 1280, 800, 1000.0, 1000.0, 640.0, 400.0, 0.0,
                DistortionModel::kRadialTangential, {0.0, 0.0, 0.0, 0.0, 0.0}, r, -r * centre);
}

// `n` cameras on a circle of radius 3 m at 1 m height, evenly spaced.
inline Rig CircleRig(int n) {
  Rig rig;
  for (int c = 0; c < n; ++c) {
    const double a = 2.0 * std::numbers::pi * c / n;
    rig.Add(LookAtOrigin("cam" + std::to_string(c),
                         Eigen::Vector3d(3.0 * std::cos(a), 3.0 * std::sin(a), 1.0)));
  }
  return rig;
}

// Owns the inputs a DiagnoseContext refers to.
struct StepInputs {
  Rig rig;
  MarkerTrajectories lm;
  DiagnoseOptions opt;
  std::unique_ptr<internal::DiagnoseContext> ctx;

  StepInputs(Rig r, int frames, std::vector<std::string> names, double fps = 100.0)
      : rig(std::move(r)), lm(frames, std::move(names), TimeBase::Constant(fps)) {
    opt.threads = 1;
  }
  // (Re)builds the context (after lm, rig and opt are set).
  internal::DiagnoseContext& Context() {
    ctx = std::make_unique<internal::DiagnoseContext>(rig, lm, opt);
    return *ctx;
  }
  // An observation of landmark l at frame f in camera c: the exact projection of the landmark's
  // position plus `pixel_error`; residual `residual`, used.
  ObservationRecord Observe(int f, int l, int c, const Eigen::Vector2d& pixel_error,
                            const Eigen::Vector2d& residual = Eigen::Vector2d::Zero()) const {
    ObservationRecord r;
    r.frame = f;
    r.landmark = l;
    r.camera = c;
    r.pixel = *rig.camera(c).Project(lm.position(f, l)) + pixel_error;
    r.residual = residual;
    r.used = true;
    return r;
  }
};

}  // namespace kt::reconstruct::steptest
