// Smooth analytic joint-angle trajectories with exact derivatives, and the exact landmark
// positions, velocities and accelerations they produce through a model's forward kinematics.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "kinetrace/skeleton/model.h"

namespace kt::synthetic {

// One coordinate's trajectory:
//   q(t) = offset + rate·t + Σ_k [c_k cos(2πk f t) + s_k sin(2πk f t)]
//          + Σ_j A_j exp(−(t − t_j)²/(2 w_j²))
// (radians or metres; f in Hz, t in seconds). Value, first and second derivative are analytic.
struct CoordinateTrajectory {
  double offset = 0.0;
  double rate = 0.0;
  double frequency_hz = 0.0;
  std::vector<double> cos_terms;  // c_1, c_2, …
  std::vector<double> sin_terms;  // s_1, s_2, …
  struct Pulse {
    double amplitude = 0.0;
    double centre_s = 0.0;
    double width_s = 0.01;
  };
  std::vector<Pulse> pulses;

  // q, q̇, q̈ at time t.
  void Evaluate(double t, double* q, double* qd, double* qdd) const;
};

// A motion: one trajectory per model coordinate (in model order).
struct Motion {
  std::string name;
  std::vector<CoordinateTrajectory> coordinates;

  // q, q̇, q̈ (each of model size) at time t.
  void Evaluate(double t, Eigen::VectorXd* q, Eigen::VectorXd* qd, Eigen::VectorXd* qdd) const;
};

struct WalkOptions {
  double speed_m_s = 1.2;         // forward (+X) walking speed
  double cycle_s = 1.1;           // gait-cycle duration
  double start_x_m = -1.8;        // pelvis X at t = 0
  double start_z_m = 0.0;         // lateral position of the walking line
  double heading_deg = 0.0;       // rotation of the walking direction about +Y
  double standing_height_m = -1;  // pelvis height; < 0: from the model (feet on the floor)
};

// A walking-like gait for a model with the built-in model's coordinate names (pelvis_*, hip_*,
// knee_angle_*, ankle_angle_*, subtalar_angle_*, lumbar_*; missing names keep their default).
// Joint angles follow typical sagittal gait curves (3 harmonics, OpenSim sign conventions:
// hip flexion +, knee flexion −, ankle dorsiflexion +), the left side half a cycle behind the
// right; the pelvis advances at `speed_m_s` with a vertical oscillation at twice the step
// frequency. Every value stays inside the coordinates' ranges (checked; kt::Error otherwise).
Motion WalkMotion(const skeleton::Model& model, const WalkOptions& options = {});

// A walk with a short high-acceleration event: at `impact_time_s` the pelvis drops by
// `drop_m` and recovers over a Gaussian pulse of width `width_s` (≈ 30–50 g peak at the
// defaults, like a foot impact), and the stance knee flexes with it.
Motion ImpactMotion(const skeleton::Model& model, const WalkOptions& options = {},
                    double impact_time_s = 1.5, double drop_m = 0.03, double width_s = 0.012);

// Exact positions, velocities and accelerations of every model marker at the given times
// (world frame, metres; from the motion's analytic derivatives through the model's forward
// kinematics, no finite differences). Each output is times.size() × (3·markers), row = frame,
// columns x,y,z of marker 0, then marker 1, …
struct LandmarkTruth {
  Eigen::MatrixXd position;
  Eigen::MatrixXd velocity;
  Eigen::MatrixXd acceleration;
  Eigen::MatrixXd coordinates;  // times.size() × coordinates (radians / metres)
};
LandmarkTruth EvaluateLandmarks(const skeleton::Model& model, const Motion& motion,
                                const std::vector<double>& times);

}  // namespace kt::synthetic
