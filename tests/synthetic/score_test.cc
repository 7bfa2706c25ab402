#include "kinetrace/synthetic/score.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kinetrace/core/error.h"

namespace kt::synthetic {
namespace {

Camera MakeCamera(const std::string& name, double fx, double cx, const Eigen::Vector3d& t) {
  return Camera(name, 640, 480, fx, fx, cx, 240.0, 0.0, DistortionModel::kRadialTangential,
                {0, 0, 0, 0, 0}, Eigen::Matrix3d::Identity(), t);
}

TEST(Score, CalibrationErrorIsTheWorstCamera) {
  const Rig truth({MakeCamera("a", 1000, 320, {0, 0, 0}), MakeCamera("b", 1000, 320, {1, 0, 0})});
  // b: fx 1 % high, principal point 3 px off, centre 10 mm off (C = −t for R = I).
  const Rig estimate(
      {MakeCamera("b", 1010, 323, {1.0, 0.0, 0.01}), MakeCamera("a", 1000, 320, {0, 0, 0})});
  const CalibrationError e = CompareCalibration(truth, estimate, "est.toml");
  EXPECT_NEAR(e.focal_pct, 1.0, 1e-9);
  EXPECT_NEAR(e.principal_px, 3.0, 1e-12);
  EXPECT_NEAR(e.rotation_deg, 0.0, 1e-9);
  EXPECT_NEAR(e.position_mm, 10.0, 1e-9);
  try {
    CompareCalibration(truth, Rig({MakeCamera("a", 1000, 320, {0, 0, 0})}), "est.toml");
    ADD_FAILURE() << "missing camera accepted";
  } catch (const Error& err) {
    EXPECT_EQ(err.file(), "est.toml");
  }
}

TEST(Score, PositionRmsSplitsRawAndBridgedSamples) {
  const TimeBase tb = TimeBase::Constant(100.0);
  MarkerTrajectories truth(4, {"m", "unmatched"}, tb), est(4, {"m"}, tb), raw(4, {"m"}, tb);
  for (std::size_t f = 0; f < 4; ++f) {
    truth.SetSample(f, 0, Eigen::Vector3d(f, 0, 0), 0.0, 0);
    truth.SetSample(f, 1, Eigen::Vector3d(0, 0, 0), 0.0, 0);
    // 3-4-0 mm off on frames 0-2 (raw samples), 12 mm on frame 3 (bridged).
    const Eigen::Vector3d off =
        f < 3 ? Eigen::Vector3d(0.003, 0.004, 0) : Eigen::Vector3d(0, 0, 0.012);
    est.SetSample(f, 0, truth.position(f, 0) + off, 0.0, 0);
    if (f < 3) raw.SetSample(f, 0, truth.position(f, 0), 0.0, 0);
  }
  const PositionScore all = PositionRms(truth, est);
  EXPECT_NEAR(all.rms_m, std::sqrt((3 * 25e-6 + 144e-6) / 4), 1e-12);
  EXPECT_EQ(all.samples, 4);
  EXPECT_DOUBLE_EQ(all.valid_fraction, 1.0);
  const PositionScore on_raw = PositionRms(truth, est, Samples::kRawValid, &raw);
  EXPECT_NEAR(on_raw.rms_m, 0.005, 1e-12);
  EXPECT_EQ(on_raw.samples, 3);
  const PositionScore bridged = PositionRms(truth, est, Samples::kRawMissing, &raw);
  EXPECT_NEAR(bridged.rms_m, 0.012, 1e-12);
  EXPECT_EQ(bridged.samples, 1);
  const PositionScore none = PositionRms(truth, MarkerTrajectories(4, {"m"}, tb));
  EXPECT_TRUE(std::isnan(none.rms_m));
  EXPECT_EQ(none.samples, 0);
}

TEST(Score, DerivativeAndCoordinateRms) {
  Table truth, est;
  truth.column_labels = est.column_labels = {"time", "m_vx", "m_vy", "m_vz", "m_ax", "knee"};
  truth.values = Eigen::MatrixXd::Zero(2, 6);
  est.values = Eigen::MatrixXd::Zero(2, 6);
  est.values(0, 1) = 0.3;              // velocity x off by 0.3 m/s in one of two rows
  est.values(1, 4) = 2.0;              // acceleration x off by 2 m/s² in one of two rows
  est.values.col(5).setConstant(1.5);  // knee 1.5° off everywhere
  const DerivativeScore d = DerivativeRms(truth, est);
  EXPECT_NEAR(d.velocity_rms, std::sqrt(0.09 / 6) * std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(d.acceleration_rms, std::sqrt(4.0 / 2) * std::sqrt(3.0), 1e-12);
  skeleton::Model model;
  skeleton::Coordinate knee;
  knee.name = "knee";
  model.coordinates.push_back(knee);
  const CoordinateScore c = CoordinateRms(model, truth, est);
  EXPECT_NEAR(c.rotation_deg, 1.5, 1e-12);
  EXPECT_TRUE(std::isnan(c.translation_m));
  EXPECT_EQ(c.worst, "knee 1.50°");
}

}  // namespace
}  // namespace kt::synthetic
