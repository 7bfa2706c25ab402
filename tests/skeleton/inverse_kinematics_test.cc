#include "kinetrace/skeleton/inverse_kinematics.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <random>

#include "ik_test_model.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/io/file_util.h"
#include "kinetrace/core/io/mot.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/skeleton/rigid_fit.h"
#include "test_support.h"

namespace kt::skeleton {
namespace {

using testing::GaitLikePose;
using testing::LegsModel;
using testing::SyntheticMarkers;
constexpr double kPi = std::numbers::pi;
constexpr double kRate = 100.0;

std::vector<Eigen::VectorXd> GaitPoses(const Model& m, std::size_t n) {
  std::vector<Eigen::VectorXd> poses;
  for (std::size_t f = 0; f < n; ++f) poses.push_back(GaitLikePose(m, f, kRate));
  return poses;
}

double MaxCoordinateError(const Model& m, const IkResult& r,
                          const std::vector<Eigen::VectorXd>& truth) {
  double e = 0.0;
  for (const IkFrameResult& f : r.frames) {
    for (std::size_t c = 0; c < m.coordinates.size(); ++c) {
      e = std::max(e, std::abs(f.coordinates[c] - truth[f.data_frame][c]));
    }
  }
  return e;
}

// ---- rigid fit ----

TEST(RigidFit, RecoversTransformAndCorrectsReflection) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(3.0 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized())
            .toRotationMatrix();
    const Eigen::Vector3d t(u(rng), u(rng), u(rng));
    // Planar point sets (z = 0) are where the determinant correction matters: the SVD alone
    // can return the mirror image.
    const int n = 3 + trial % 4;
    Eigen::Matrix3Xd local(3, n);
    for (int k = 0; k < n; ++k)
      local.col(k) << 0.1 * u(rng), 0.1 * u(rng), trial % 2 ? 0.0 : 0.1 * u(rng);
    const Eigen::Matrix3Xd world = (r * local).colwise() + t;
    const auto fit = FitRigidTransform(local, world);
    ASSERT_TRUE(fit.has_value());
    EXPECT_NEAR(fit->rotation.determinant(), 1.0, 1e-12);
    EXPECT_LT((fit->rotation - r).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_LT((fit->translation - t).cwiseAbs().maxCoeff(), 1e-10);
  }
}

TEST(RigidFit, LeastSquaresWithNoiseAndRefusals) {
  // The fit of noisy points: its residual is no larger than that of the true transform.
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.002);
  const Eigen::Matrix3d r = RotationFromBodyFixedXyz({0.3, -1.2, 2.5});
  const Eigen::Vector3d t(0.5, 1.0, -0.2);
  Eigen::Matrix3Xd local(3, 5);
  local << 0.1, -0.1, 0.0, 0.05, 0.02, 0.0, 0.1, -0.1, 0.03, 0.0, 0.02, 0.01, 0.1, -0.05, 0.0;
  Eigen::Matrix3Xd world = (r * local).colwise() + t;
  for (int k = 0; k < 5; ++k) world.col(k) += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  const auto fit = FitRigidTransform(local, world);
  ASSERT_TRUE(fit.has_value());
  const double fit_err =
      (((fit->rotation * local).colwise() + fit->translation) - world).squaredNorm();
  const double true_err = (((r * local).colwise() + t) - world).squaredNorm();
  EXPECT_LE(fit_err, true_err);
  EXPECT_LT(Eigen::AngleAxisd(fit->rotation.transpose() * r).angle(), 0.05);
  // Collinear, too few, mismatched sizes: refused.
  Eigen::Matrix3Xd line(3, 4);
  line << 0, 1, 2, 3, 0, 2, 4, 6, 0, 0, 0, 0;
  EXPECT_FALSE(FitRigidTransform(line, line).has_value());
  EXPECT_FALSE(FitRigidTransform(local.leftCols(2), world.leftCols(2)).has_value());
  EXPECT_FALSE(FitRigidTransform(local, world.leftCols(4)).has_value());
}

// ---- inverse kinematics against truth ----

TEST(InverseKinematics, RecoversSmoothGaitExactly) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 120);
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  IkOptions opt;
  opt.chunk_frames = 50;
  const IkResult r = SolveInverseKinematics(m, data, {}, opt);
  ASSERT_EQ(r.frames.size(), 120u);
  EXPECT_EQ(r.summary.frames_failed, 0u);
  EXPECT_EQ(r.summary.chunks, 3u);
  for (const IkFrameResult& f : r.frames) {
    ASSERT_TRUE(f.valid) << f.reason;
    EXPECT_EQ(f.status, IkFrameStatus::kSolved);
    EXPECT_EQ(f.initialised, f.data_frame % 50 == 0);
    EXPECT_LT(f.marker_error_max, 1e-7);
  }
  EXPECT_LT(MaxCoordinateError(m, r, truth), 1e-6);
  EXPECT_LT(r.summary.marker_rms_mean_m, 1e-9);
  // mtp is locked and stays at its default.
  EXPECT_EQ(r.frames[7].coordinates[m.FindCoordinate("mtp_angle_r")], 0.0);
  EXPECT_TRUE(r.summary.model_markers_without_data.empty());
  EXPECT_TRUE(r.summary.unobserved_coordinates.empty());
}

TEST(InverseKinematics, RobustInitialisationFromLargeAngles) {
  // Independent random poses far from the default, pelvis turned ±170° about the vertical; each
  // frame is its own chunk, so every frame starts from the default pose.
  const Model m = LegsModel();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::VectorXd> truth;
  for (int f = 0; f < 12; ++f) {
    Eigen::VectorXd q = m.DefaultCoordinates();
    auto set = [&](const char* n, double v) { q[m.FindCoordinate(n)] = v; };
    set("pelvis_rotation", (f % 2 ? 170.0 : -170.0) * kPi / 180.0);
    set("pelvis_tilt", 0.4 * u(rng));
    set("pelvis_list", 0.4 * u(rng));
    set("pelvis_tx", 3.0 * u(rng));
    set("pelvis_ty", 0.9 + 0.1 * u(rng));
    set("pelvis_tz", 2.0 * u(rng));
    for (const char* s : {"_r", "_l"}) {
      set((std::string("hip_flexion") + s).c_str(), 1.0 * u(rng));
      set((std::string("hip_adduction") + s).c_str(), 0.5 * u(rng));
      set((std::string("hip_rotation") + s).c_str(), 0.6 * u(rng));
      set((std::string("knee_angle") + s).c_str(), -1.0 + 0.9 * u(rng));
      set((std::string("ankle_angle") + s).c_str(), 0.5 * u(rng));
      set((std::string("subtalar_angle") + s).c_str(), 0.4 * u(rng));
    }
    set("lumbar_extension", 0.5 * u(rng));
    set("lumbar_bending", 0.4 * u(rng));
    set("lumbar_rotation", 0.5 * u(rng));
    truth.push_back(q);
  }
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  IkOptions opt;
  opt.chunk_frames = 1;
  opt.unwrap_angles = false;
  const IkResult r = SolveInverseKinematics(m, data, {}, opt);
  for (const IkFrameResult& f : r.frames) {
    ASSERT_TRUE(f.valid) << f.reason;
    EXPECT_TRUE(f.initialised);
  }
  EXPECT_LT(MaxCoordinateError(m, r, truth), 1e-6);
}

// An independent reference: the OpenSim objective written out with automatic differentiation
// through the templated forward kinematics, minimised by Ceres from the truth-free start `q0`.
struct ReferenceCost {
  const Model* m;
  std::vector<Eigen::Vector3d> x;
  std::vector<double> w;                                         // 0 = marker missing
  std::vector<std::pair<int, std::pair<double, double>>> goals;  // coordinate, (ω, target)
  template <typename T>
  bool operator()(T const* const* params, T* res) const {
    const T* q = params[0];
    const auto p = ComputeMarkerPositions(*m, q);
    double wsum = 0.0;
    for (double v : w) wsum += v;
    for (std::size_t i = 0; i < x.size(); ++i) {
      for (int a = 0; a < 3; ++a) {
        res[3 * i + a] = T(std::sqrt(w[i] / wsum)) * (p(a, i) - T(x[i][a]));
      }
    }
    for (std::size_t g = 0; g < goals.size(); ++g) {
      res[3 * x.size() + g] =
          T(std::sqrt(goals[g].second.first)) * (q[goals[g].first] - T(goals[g].second.second));
    }
    return true;
  }
};

TEST(InverseKinematics, MatchesAutodiffReferenceWithWeightsNoiseAndTasks) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 5);
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate, 0.004, 7);
  IkTasks tasks;
  tasks.marker_tasks = {{"R.Heel", true, 5.0}, {"Top.Head", true, 0.2}, {"Sternum", true, 3.0}};
  tasks.coordinate_goals = {{"lumbar_rotation", 2.0, 0.3, {}}, {"hip_rotation_l", 0.5, -0.2, {}}};
  IkOptions opt;
  opt.accuracy = 1e-8;
  const IkResult r = SolveInverseKinematics(m, data, tasks, opt);
  for (std::size_t f = 0; f < 5; ++f) {
    ASSERT_TRUE(r.frames[f].valid);
    ReferenceCost rc{&m, {}, {}, {}};
    for (std::size_t i = 0; i < m.markers.size(); ++i) {
      rc.x.push_back(data.position(f, i));
      double w = 1.0;
      if (m.markers[i].name == "R.Heel") w = 5.0;
      if (m.markers[i].name == "Top.Head") w = 0.2;
      if (m.markers[i].name == "Sternum") w = 3.0;
      rc.w.push_back(w);
    }
    rc.goals = {{m.FindCoordinate("lumbar_rotation"), {2.0, 0.3}},
                {m.FindCoordinate("hip_rotation_l"), {0.5, -0.2}}};
    const int nres = 3 * static_cast<int>(m.markers.size()) + 2;
    std::vector<double> q(truth[f].data(), truth[f].data() + truth[f].size());
    ceres::Problem problem;
    auto* cost = new ceres::DynamicAutoDiffCostFunction<ReferenceCost, 8>(new ReferenceCost(rc));
    cost->AddParameterBlock(static_cast<int>(q.size()));
    cost->SetNumResiduals(nres);
    problem.AddResidualBlock(cost, nullptr, q.data());
    problem.SetManifold(q.data(), new ceres::SubsetManifold(static_cast<int>(q.size()),
                                                            {m.FindCoordinate("mtp_angle_r"),
                                                             m.FindCoordinate("mtp_angle_l")}));
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.function_tolerance = 1e-16;
    so.parameter_tolerance = 1e-14;
    so.gradient_tolerance = 1e-16;
    ceres::Solver::Summary sum;
    ceres::Solve(so, &problem, &sum);
    for (std::size_t c = 0; c < q.size(); ++c) {
      EXPECT_NEAR(r.frames[f].coordinates[c], q[c], 2e-6) << m.coordinates[c].name;
    }
    EXPECT_NEAR(r.frames[f].cost, sum.final_cost, 1e-10);
    // Marker errors are unweighted distances, as OpenSim reports them.
    const Eigen::Matrix3Xd p = ComputeMarkerPositions(m, r.frames[f].coordinates.data());
    double sse = 0.0, dmax = 0.0;
    for (std::size_t i = 0; i < m.markers.size(); ++i) {
      const Eigen::Vector3d e = p.col(i) - data.position(f, i);
      sse += e.squaredNorm();
      dmax = std::max(dmax, e.norm());
      EXPECT_LT((r.frames[f].marker_residuals.col(i) - e).norm(), 1e-12);
    }
    EXPECT_NEAR(r.frames[f].total_squared_error, sse, 1e-12);
    EXPECT_NEAR(r.frames[f].marker_error_rms, std::sqrt(sse / 31.0), 1e-12);
    EXPECT_NEAR(r.frames[f].marker_error_max, dmax, 1e-12);
  }
}

TEST(InverseKinematics, MissingMarkersAndUnmatchedNames) {
  Model m = LegsModel();
  const auto truth = GaitPoses(m, 40);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  // Scattered NaN samples, one marker missing for the whole trial, an extra data marker, and a
  // model marker the data lacks.
  const std::size_t heel = *data.FindMarker("L.Heel");
  for (std::size_t f = 0; f < 40; ++f) {
    data.SetMissing(f, heel);
    if (f % 3 == 0) data.SetMissing(f, *data.FindMarker("R.Thigh.Front"));
    if (f % 5 == 1)
      data.SetPosition(f, *data.FindMarker("Sternum"), Eigen::Vector3d::Constant(NAN));
  }
  data.set_marker_name(*data.FindMarker("Top.Head"), "Not.In.Model");
  const IkResult r = SolveInverseKinematics(m, data);
  EXPECT_EQ(r.summary.frames_failed, 0u);
  EXPECT_LT(MaxCoordinateError(m, r, truth), 1e-6);
  ASSERT_EQ(r.summary.model_markers_without_data, std::vector<std::string>{"Top.Head"});
  ASSERT_EQ(r.summary.data_markers_not_in_model, std::vector<std::string>{"Not.In.Model"});
  const auto it = std::find(r.marker_names.begin(), r.marker_names.end(), "L.Heel");
  ASSERT_NE(it, r.marker_names.end());
  EXPECT_TRUE(std::isnan(r.frames[3].marker_residuals(0, it - r.marker_names.begin())));
  EXPECT_EQ(r.frames[0].valid_markers, 31 - 3);  // Top.Head absent, L.Heel, R.Thigh.Front
  EXPECT_EQ(r.frames[1].valid_markers, 31 - 3);  // Top.Head, L.Heel, Sternum (NaN position)
}

TEST(InverseKinematics, PartialSolutionsLeaveUnobservedCoordinatesOut) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 30);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  // Frames 20–21: every right-shank and foot marker missing: knee, ankle and subtalar angles of
  // the right leg depend on no valid marker; every other coordinate is determined.
  for (const char* n : {"R.Shank.Upper", "R.Shank.Front", "R.Shank.Rear", "R.Heel", "R.Midfoot.Sup",
                        "R.Midfoot.Lat", "R.Toe.Lat", "R.Toe.Med", "R.Toe.Tip"}) {
    data.SetMissing(20, *data.FindMarker(n));
    data.SetMissing(21, *data.FindMarker(n));
  }
  IkOptions opt;
  opt.chunk_frames = 100;
  opt.partial_solutions = true;
  const IkResult r = SolveInverseKinematics(m, data, {}, opt);
  EXPECT_EQ(r.summary.frames_failed, 0u);
  const std::vector<std::string> expected = {"knee_angle_r", "ankle_angle_r", "subtalar_angle_r"};
  for (int f : {20, 21}) {
    const IkFrameResult& fr = r.frames[f];
    ASSERT_TRUE(fr.valid) << fr.reason;
    EXPECT_NE(fr.reason.find("partial: undetermined"), std::string::npos) << fr.reason;
    std::vector<std::string> und = fr.undetermined;
    std::sort(und.begin(), und.end());
    std::vector<std::string> exp = expected;
    std::sort(exp.begin(), exp.end());
    EXPECT_EQ(und, exp);
    for (std::size_t c = 0; c < m.coordinates.size(); ++c) {
      const bool is_und = std::find(exp.begin(), exp.end(), m.coordinates[c].name) != exp.end();
      if (is_und) {
        EXPECT_TRUE(std::isnan(fr.coordinates[c])) << m.coordinates[c].name;
      } else {
        EXPECT_NEAR(fr.coordinates[c], truth[f][c], 1e-6) << m.coordinates[c].name;
      }
    }
  }
  // Frames with every marker are not affected.
  EXPECT_TRUE(r.frames[22].undetermined.empty());
  for (std::size_t c = 0; c < m.coordinates.size(); ++c) {
    EXPECT_NEAR(r.frames[22].coordinates[c], truth[22][c], 1e-6);
  }
}

// Thigh and shank unseen, foot seen: the foot's pose is reached with the knee bent either way
// (two exact solutions), so the whole leg chain is undetermined rather than possibly mirrored.
TEST(InverseKinematics, PartialSolutionsLeaveAmbiguousChainsOut) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 30);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  for (const char* n : {"R.Thigh.Upper", "R.Thigh.Front", "R.Thigh.Rear", "R.Shank.Upper",
                        "R.Shank.Front", "R.Shank.Rear"}) {
    data.SetMissing(20, *data.FindMarker(n));
  }
  IkOptions opt;
  opt.chunk_frames = 100;
  opt.partial_solutions = true;
  const IkResult r = SolveInverseKinematics(m, data, {}, opt);
  const IkFrameResult& fr = r.frames[20];
  ASSERT_TRUE(fr.valid) << fr.reason;
  std::vector<std::string> und = fr.undetermined;
  std::sort(und.begin(), und.end());
  const std::vector<std::string> expected = {"ankle_angle_r", "hip_adduction_r",
                                             "hip_flexion_r", "hip_rotation_r",
                                             "knee_angle_r",  "subtalar_angle_r"};
  EXPECT_EQ(und, expected);
  for (std::size_t c = 0; c < m.coordinates.size(); ++c) {
    if (std::find(expected.begin(), expected.end(), m.coordinates[c].name) != expected.end()) {
      EXPECT_TRUE(std::isnan(fr.coordinates[c])) << m.coordinates[c].name;
    } else {
      EXPECT_NEAR(fr.coordinates[c], truth[20][c], 1e-6) << m.coordinates[c].name;
    }
  }
  // With only the thigh unseen the shank fixes the knee: nothing is left out.
  MarkerTrajectories thigh = SyntheticMarkers(m, truth, kRate);
  for (const char* n : {"R.Thigh.Upper", "R.Thigh.Front", "R.Thigh.Rear"}) {
    thigh.SetMissing(20, *thigh.FindMarker(n));
  }
  const IkResult r2 = SolveInverseKinematics(m, thigh, {}, opt);
  EXPECT_TRUE(r2.frames[20].undetermined.empty()) << r2.frames[20].reason;
  EXPECT_LT(MaxCoordinateError(m, r2, truth), 1e-6);
}

TEST(InverseKinematics, TooFewMarkersAndRankDeficientFramesFail) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 30);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  // Frame 10: only 2 markers. Frames 20–21: every right-shank and foot marker missing (enough
  // markers in number, but the right knee, ankle and subtalar angles are undetermined).
  for (std::size_t i = 2; i < m.markers.size(); ++i) data.SetMissing(10, i);
  for (const char* n : {"R.Shank.Upper", "R.Shank.Front", "R.Shank.Rear", "R.Heel", "R.Midfoot.Sup",
                        "R.Midfoot.Lat", "R.Toe.Lat", "R.Toe.Med", "R.Toe.Tip"}) {
    data.SetMissing(20, *data.FindMarker(n));
    data.SetMissing(21, *data.FindMarker(n));
  }
  IkOptions opt;
  opt.chunk_frames = 100;
  const IkResult r = SolveInverseKinematics(m, data, {}, opt);
  const IkFrameResult& few = r.frames[10];
  EXPECT_FALSE(few.valid);
  EXPECT_EQ(few.status, IkFrameStatus::kTooFewMarkers);
  EXPECT_NE(few.reason.find("2 valid markers"), std::string::npos) << few.reason;
  EXPECT_TRUE(std::isnan(few.coordinates[0]));
  EXPECT_TRUE(std::isnan(few.marker_error_rms));
  EXPECT_TRUE(r.frames[11].valid);
  EXPECT_TRUE(r.frames[11].initialised);
  EXPECT_FALSE(r.frames[12].initialised);
  for (int f : {20, 21}) {
    EXPECT_FALSE(r.frames[f].valid);
    EXPECT_EQ(r.frames[f].status, IkFrameStatus::kRankDeficient);
    EXPECT_NE(r.frames[f].reason.find("knee_angle_r"), std::string::npos) << r.frames[f].reason;
    EXPECT_NE(r.frames[f].reason.find("subtalar_angle_r"), std::string::npos);
    EXPECT_TRUE(std::isnan(r.frames[f].coordinates[5]));
  }
  EXPECT_TRUE(r.frames[22].initialised);
  EXPECT_EQ(r.summary.frames_failed, 3u);
  for (const IkFrameResult& f : r.frames) {
    if (!f.valid) continue;
    for (std::size_t c = 0; c < m.coordinates.size(); ++c) {
      EXPECT_NEAR(f.coordinates[c], truth[f.data_frame][c], 1e-6);
    }
  }
}

// Only the three pelvis markers have data: the pelvis pose is determined, every other unlocked
// coordinate moves no observed marker and must come out NaN (not its default), in every frame;
// the locked mtp angles keep their default.
TEST(InverseKinematics, CoordinatesNoMarkerMovesAreNaN) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 12);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  const std::vector<std::string> pelvis_markers = {"R.ASIS", "L.ASIS", "V.Sacral"};
  for (std::size_t i = 0; i < data.num_markers(); ++i) {
    const std::string name = data.marker_names()[i];
    if (std::find(pelvis_markers.begin(), pelvis_markers.end(), name) == pelvis_markers.end()) {
      data.set_marker_name(i, "Other." + name);
    }
  }
  const std::vector<std::string> pelvis = {"pelvis_tilt", "pelvis_list", "pelvis_rotation",
                                           "pelvis_tx",   "pelvis_ty",   "pelvis_tz"};
  // The truth: the pelvis coordinates are determined; the locked ones stay; all others not.
  std::vector<std::string> expected_unobserved;
  for (const Coordinate& c : m.coordinates) {
    if (!c.locked && std::find(pelvis.begin(), pelvis.end(), c.name) == pelvis.end()) {
      expected_unobserved.push_back(c.name);
    }
  }
  ASSERT_EQ(expected_unobserved.size(), 23u - 6u - 2u);
  for (bool partial : {false, true}) {
    IkOptions opt;
    opt.partial_solutions = partial;
    const IkResult r = SolveInverseKinematics(m, data, {}, opt);
    EXPECT_EQ(r.summary.frames_failed, 0u);
    EXPECT_EQ(r.summary.unobserved_coordinates, expected_unobserved);
    for (const IkFrameResult& f : r.frames) {
      ASSERT_TRUE(f.valid) << f.reason;
      for (std::size_t c = 0; c < m.coordinates.size(); ++c) {
        const Coordinate& co = m.coordinates[c];
        if (co.locked) {
          EXPECT_EQ(f.coordinates[c], co.default_value) << co.name;
        } else if (std::find(pelvis.begin(), pelvis.end(), co.name) != pelvis.end()) {
          EXPECT_NEAR(f.coordinates[c], truth[f.data_frame][c], 1e-6) << co.name;
        } else {
          EXPECT_TRUE(std::isnan(f.coordinates[c])) << co.name << " = " << f.coordinates[c];
        }
      }
      EXPECT_LT(f.marker_error_rms, 1e-9);
    }
    // The MOT says so too: "nan", read back as NaN; the pelvis as solved.
    kt::testing::TempDir dir;
    WriteIkCoordinates(dir.file("ik.mot"), m, r);
    EXPECT_NE(kt::ReadFileToString(dir.file("ik.mot")).find("nan"), std::string::npos);
    const kt::Table mot = kt::ReadMot(dir.file("ik.mot"));
    EXPECT_TRUE(std::isnan(mot.values(3, mot.column("knee_angle_r"))));
    EXPECT_NEAR(mot.values(3, mot.column("pelvis_tx")), truth[3][m.FindCoordinate("pelvis_tx")],
                1e-6);
  }
}

// No model marker has data: no coordinate can be determined, so no frame is solved (not a pose
// of defaults reported as solved).
TEST(InverseKinematics, NoObservedMarkerFailsEveryFrame) {
  const Model m = LegsModel();
  MarkerTrajectories data = SyntheticMarkers(m, GaitPoses(m, 5), kRate);
  for (std::size_t i = 0; i < data.num_markers(); ++i) {
    data.set_marker_name(i, "Other." + data.marker_names()[i]);
  }
  const IkResult r = SolveInverseKinematics(m, data);
  EXPECT_EQ(r.summary.frames, 5u);
  EXPECT_EQ(r.summary.frames_failed, 5u);
  EXPECT_TRUE(std::isnan(r.summary.marker_rms_mean_m));
  for (const IkFrameResult& f : r.frames) {
    EXPECT_FALSE(f.valid);
    EXPECT_EQ(f.status, IkFrameStatus::kTooFewMarkers);
    EXPECT_NE(f.reason.find("moves any"), std::string::npos) << f.reason;
    EXPECT_TRUE(f.coordinates.array().isNaN().all());
  }
}

TEST(InverseKinematics, BitwiseIdenticalForAnyThreadCount) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 70);
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate, 0.002, 3);
  IkOptions opt;
  opt.chunk_frames = 9;
  opt.robust_loss = IkOptions::RobustLoss::kHuber;
  opt.robust_scale_m = 0.003;
  std::vector<IkResult> results;
  for (int threads : {1, 2, 3}) {
    opt.threads = threads;
    results.push_back(SolveInverseKinematics(m, data, {}, opt));
    EXPECT_EQ(results.back().summary.threads, threads);
  }
  for (int k = 1; k < 3; ++k) {
    ASSERT_EQ(results[k].frames.size(), results[0].frames.size());
    for (std::size_t f = 0; f < results[0].frames.size(); ++f) {
      const Eigen::VectorXd& a = results[0].frames[f].coordinates;
      const Eigen::VectorXd& b = results[k].frames[f].coordinates;
      ASSERT_EQ(std::memcmp(a.data(), b.data(), sizeof(double) * a.size()), 0) << f;
      EXPECT_EQ(results[0].frames[f].iterations, results[k].frames[f].iterations);
      EXPECT_EQ(std::memcmp(&results[0].frames[f].cost, &results[k].frames[f].cost, 8), 0);
    }
  }
}

TEST(InverseKinematics, UnwrapsAnglesAcrossChunks) {
  // The pelvis turns from 160° to 200° (through ±180°); chunks of 7 frames re-initialise near
  // the default (0°) branch, at −170° rather than 190°: the output must still be continuous.
  const Model m = LegsModel();
  std::vector<Eigen::VectorXd> truth;
  for (std::size_t f = 0; f < 40; ++f) {
    Eigen::VectorXd q = GaitLikePose(m, f, kRate);
    q[m.FindCoordinate("pelvis_rotation")] = (160.0 + f) * kPi / 180.0;
    truth.push_back(q);
  }
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  IkOptions opt;
  opt.chunk_frames = 7;
  const IkResult r = SolveInverseKinematics(m, data, {}, opt);
  EXPECT_LT(MaxCoordinateError(m, r, truth), 1e-6);
  opt.unwrap_angles = false;
  const IkResult raw = SolveInverseKinematics(m, data, {}, opt);
  const int c = m.FindCoordinate("pelvis_rotation");
  EXPECT_LT(raw.frames[35].coordinates[c], 0.0);  // the wrapped branch without unwrapping
}

TEST(InverseKinematics, RobustLossRejectsMislabelledMarker) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 10);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate, 0.001, 9);
  // R.Shank.Front mislabelled: the data hold another point 8 cm away in every frame.
  const std::size_t bad = *data.FindMarker("R.Shank.Front");
  for (std::size_t f = 0; f < 10; ++f) {
    data.SetPosition(f, bad, data.position(f, bad) + Eigen::Vector3d(0.05, -0.06, 0.02));
  }
  const int knee = m.FindCoordinate("knee_angle_r");
  const int hip = m.FindCoordinate("hip_flexion_r");
  const IkResult plain = SolveInverseKinematics(m, data);
  IkOptions opt;
  opt.robust_loss = IkOptions::RobustLoss::kCauchy;
  opt.robust_scale_m = 0.005;
  const IkResult robust = SolveInverseKinematics(m, data, {}, opt);
  double plain_err = 0.0, robust_err = 0.0;
  for (std::size_t f = 0; f < 10; ++f) {
    ASSERT_TRUE(robust.frames[f].valid);
    for (int c : {knee, hip}) {
      plain_err = std::max(plain_err, std::abs(plain.frames[f].coordinates[c] - truth[f][c]));
      robust_err = std::max(robust_err, std::abs(robust.frames[f].coordinates[c] - truth[f][c]));
    }
    // The mislabelled marker carries the largest error.
    EXPECT_EQ(robust.frames[f].worst_marker, "R.Shank.Front");
  }
  // 1 mm noise on short marker bases leaves ~0.5° even without the outlier.
  EXPECT_GT(plain_err, 2.0 * kPi / 180.0);
  EXPECT_LT(robust_err, 1.0 * kPi / 180.0);
  EXPECT_LT(robust_err, 0.4 * plain_err);
}

TEST(InverseKinematics, TemporalRegularisationSmooths) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 80);
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate, 0.004, 21);
  auto roughness = [&](const IkResult& r) {
    double s = 0.0;
    for (std::size_t f = 2; f < r.frames.size(); ++f) {
      s += (r.frames[f].coordinates - 2.0 * r.frames[f - 1].coordinates +
            r.frames[f - 2].coordinates)
               .squaredNorm();
    }
    return s;
  };
  IkOptions opt;
  opt.chunk_frames = 80;
  const IkResult plain = SolveInverseKinematics(m, data, {}, opt);
  opt.temporal_weight = 0.5;
  const IkResult reg = SolveInverseKinematics(m, data, {}, opt);
  EXPECT_LT(roughness(reg), 0.5 * roughness(plain));
  // Its cost includes the penalty, so it is at least the marker part of the unregularised one.
  EXPECT_GE(reg.frames[40].cost, plain.frames[40].cost);
}

TEST(InverseKinematics, ClampedBoundsLockedTimeRangeAndPerFrameTasks) {
  Model m = LegsModel();
  const int knee = m.FindCoordinate("knee_angle_r");
  const int lumbar = m.FindCoordinate("lumbar_bending");
  m.coordinates[knee].clamped = true;
  m.coordinates[knee].range_min = -0.5;  // the truth bends to −1.1
  m.coordinates[knee].range_max = 0.0;
  m.coordinates[lumbar].locked = true;
  m.coordinates[lumbar].default_value = 0.02;
  const auto truth = GaitPoses(m, 50);
  const MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  IkTasks tasks;
  IkCoordinateGoal goal{"hip_rotation_r", 1e6, 0.0, std::vector<double>(50, NAN)};
  for (std::size_t f = 0; f < 50; ++f) goal.per_frame[f] = f % 2 ? 0.25 : NAN;
  tasks.coordinate_goals.push_back(goal);
  IkOptions opt;
  opt.time_range_begin_s = 0.1;
  opt.time_range_end_s = 0.3;
  const IkResult r = SolveInverseKinematics(m, data, tasks, opt);
  ASSERT_EQ(r.frames.size(), 21u);
  EXPECT_EQ(r.frames.front().data_frame, 10u);
  EXPECT_NEAR(r.frames.back().time_s, 0.3, 1e-12);
  for (const IkFrameResult& f : r.frames) {
    ASSERT_TRUE(f.valid);
    EXPECT_GE(f.coordinates[knee], -0.5);
    if (truth[f.data_frame][knee] < -0.55) {
      EXPECT_NEAR(f.coordinates[knee], -0.5, 1e-9);
    }
    EXPECT_EQ(f.coordinates[lumbar], 0.02);
    const double hr = f.coordinates[m.FindCoordinate("hip_rotation_r")];
    // A stiff task pulls to 0.25 in odd frames (weight 1e6 against 1/m²-scaled markers).
    if (f.data_frame % 2) {
      EXPECT_NEAR(hr, 0.25, 1e-3);
    }
  }
}

TEST(InverseKinematics, WritesMotAndMarkerErrors) {
  const Model m = LegsModel();
  const auto truth = GaitPoses(m, 6);
  MarkerTrajectories data = SyntheticMarkers(m, truth, kRate);
  for (std::size_t i = 3; i < m.markers.size(); ++i) data.SetMissing(4, i);
  const IkResult r = SolveInverseKinematics(m, data);
  kt::testing::TempDir dir;
  WriteIkCoordinates(dir.file("ik.mot"), m, r);
  WriteIkMarkerErrors(dir.file("ik_marker_errors.sto"), r);
  const kt::Table mot = kt::ReadMot(dir.file("ik.mot"));
  ASSERT_EQ(mot.num_columns(), 24u);
  EXPECT_EQ(mot.column_labels[1], "pelvis_tilt");
  EXPECT_TRUE(mot.in_degrees.value_or(false));
  const std::size_t hf = mot.column("hip_flexion_r");
  EXPECT_NEAR(mot.values(2, hf), truth[2][m.FindCoordinate("hip_flexion_r")] * 180.0 / kPi, 1e-6);
  EXPECT_NEAR(mot.values(2, mot.column("pelvis_tx")), truth[2][m.FindCoordinate("pelvis_tx")],
              1e-9);
  EXPECT_TRUE(std::isnan(mot.values(4, hf)));
  const kt::Table sto = kt::ReadMot(dir.file("ik_marker_errors.sto"));
  EXPECT_EQ(sto.column_labels, (std::vector<std::string>{"time", "total_squared_error",
                                                         "marker_error_RMS", "marker_error_max"}));
  EXPECT_NEAR(sto.values(1, 0), 0.01, 1e-12);
  EXPECT_LT(sto.values(1, 2), 1e-9);
}

TEST(InverseKinematics, RejectsBadOptionsAndTasks) {
  const Model m = LegsModel();
  const MarkerTrajectories data = SyntheticMarkers(m, GaitPoses(m, 2), kRate);
  IkOptions opt;
  opt.chunk_frames = 0;
  EXPECT_THROW(SolveInverseKinematics(m, data, {}, opt), kt::Error);
  opt = {};
  opt.accuracy = 0.0;
  EXPECT_THROW(SolveInverseKinematics(m, data, {}, opt), kt::Error);
  IkTasks tasks;
  tasks.marker_tasks = {{"nope", true, 1.0}};
  EXPECT_THROW(SolveInverseKinematics(m, data, tasks), kt::Error);
  tasks = {};
  tasks.coordinate_goals = {{"knee_angle_r", 1.0, 0.0, {1.0, 2.0, 3.0}}};
  EXPECT_THROW(SolveInverseKinematics(m, data, tasks), kt::Error);
  tasks.coordinate_goals = {{"knee_angle_r", -1.0, 0.0, {}}};
  EXPECT_THROW(SolveInverseKinematics(m, data, tasks), kt::Error);
}

TEST(InverseKinematics, TasksFromSetup) {
  const Model m = LegsModel();
  IkSetup setup;
  setup.marker_tasks = {{"R.Heel", false, 1.0}};
  setup.coordinate_tasks = {
      {"knee_angle_r", true, 2.0, IkCoordinateTask::ValueType::kDefaultValue, 0},
      {"ankle_angle_r", true, 3.0, IkCoordinateTask::ValueType::kManualValue, 0.1},
      {"hip_flexion_r", true, 1.0, IkCoordinateTask::ValueType::kFromFile, 0}};
  EXPECT_THROW(IkTasksFromSetup(setup, m), kt::Error);
  kt::Table file;
  file.column_labels = {"time", "hip_flexion_r"};
  file.in_degrees = true;
  file.values.resize(3, 2);
  file.values << 0.0, 10.0, 0.01, 20.0, 0.02, 30.0;
  const IkTasks t = IkTasksFromSetup(setup, m, &file, {0.0, 0.01, 0.02, 0.03});
  ASSERT_EQ(t.coordinate_goals.size(), 3u);
  EXPECT_EQ(t.marker_tasks[0].apply, false);
  EXPECT_EQ(t.coordinate_goals[1].value, 0.1);
  ASSERT_EQ(t.coordinate_goals[2].per_frame.size(), 4u);
  EXPECT_NEAR(t.coordinate_goals[2].per_frame[1], 20.0 * kPi / 180.0, 1e-15);
  EXPECT_TRUE(std::isnan(t.coordinate_goals[2].per_frame[3]));
}

}  // namespace
}  // namespace kt::skeleton
