#include "kinetrace/synthetic/motion.h"

#include <cmath>
#include <numbers>
#include <string>

#include "kinetrace/core/error.h"
#include "kinetrace/skeleton/kinematics.h"
#include "kinetrace/synthetic/taylor.h"

namespace kt::synthetic {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Typical sagittal gait curves (degrees) as 3-harmonic series over the cycle, heel strike of the
// right foot at phase 0: {a0, c1, s1, c2, s2, c3, s3}. Fitted to textbook key points
// (Perry/Winter: hip +30° at heel strike, −10° at push-off; knee 5° → 18° loading response →
// 5° → 60° in swing; ankle −6° plantarflexion after heel strike, +12° late stance, −18°
// at toe-off).
constexpr double kHip[7] = {15.29, 20.22, -2.76, -5.29, -2.41, -0.22, 1.65};
constexpr double kKneeFlexion[7] = {21.7, -2.37, -18.75, -13.53, 7.97, 0.02, 4.22};
constexpr double kAnkle[7] = {-0.83, -3.97, 3.54, 3.79, -13.8, 1.0, 6.16};

// Sets trajectory harmonics from a {a0, c1, s1, …} table in degrees, scaled by `sign`, for a
// side whose cycle lags by `phase` (fraction of a cycle).
void SetHarmonics(CoordinateTrajectory* tr, const double* table, double sign, double phase,
                  double frequency_hz) {
  tr->frequency_hz = frequency_hz;
  tr->offset = sign * table[0] * kDeg;
  tr->cos_terms.assign(3, 0.0);
  tr->sin_terms.assign(3, 0.0);
  for (int k = 1; k <= 3; ++k) {
    const double c = table[2 * k - 1], s = table[2 * k];
    // f(φ − 2πk·phase) expanded into cos/sin of kφ.
    const double d = 2.0 * std::numbers::pi * k * phase;
    tr->cos_terms[k - 1] = sign * kDeg * (c * std::cos(d) - s * std::sin(d));
    tr->sin_terms[k - 1] = sign * kDeg * (s * std::cos(d) + c * std::sin(d));
  }
}

void SetSine(CoordinateTrajectory* tr, double offset, double amplitude, double harmonic,
             double phase_rad, double frequency_hz) {
  tr->frequency_hz = frequency_hz;
  tr->offset = offset;
  const int k = static_cast<int>(harmonic);
  tr->cos_terms.assign(k, 0.0);
  tr->sin_terms.assign(k, 0.0);
  tr->cos_terms[k - 1] = amplitude * std::sin(phase_rad);
  tr->sin_terms[k - 1] = amplitude * std::cos(phase_rad);
}

Taylor2 EvalTaylor(const CoordinateTrajectory& tr, double t) {
  double q, qd, qdd;
  tr.Evaluate(t, &q, &qd, &qdd);
  return {q, qd, qdd};
}

}  // namespace

void CoordinateTrajectory::Evaluate(double t, double* q, double* qd, double* qdd) const {
  double v = offset + rate * t, d1 = rate, d2 = 0.0;
  const double w = 2.0 * std::numbers::pi * frequency_hz;
  const std::size_t n = std::max(cos_terms.size(), sin_terms.size());
  for (std::size_t k = 1; k <= n; ++k) {
    const double c = k <= cos_terms.size() ? cos_terms[k - 1] : 0.0;
    const double s = k <= sin_terms.size() ? sin_terms[k - 1] : 0.0;
    const double wk = w * static_cast<double>(k);
    const double cw = std::cos(wk * t), sw = std::sin(wk * t);
    v += c * cw + s * sw;
    d1 += wk * (-c * sw + s * cw);
    d2 += -wk * wk * (c * cw + s * sw);
  }
  for (const Pulse& p : pulses) {
    const double u = (t - p.centre_s) / p.width_s;
    const double g = p.amplitude * std::exp(-0.5 * u * u);
    v += g;
    d1 += -g * u / p.width_s;
    d2 += g * (u * u - 1.0) / (p.width_s * p.width_s);
  }
  *q = v;
  *qd = d1;
  *qdd = d2;
}

void Motion::Evaluate(double t, Eigen::VectorXd* q, Eigen::VectorXd* qd,
                      Eigen::VectorXd* qdd) const {
  const Eigen::Index n = static_cast<Eigen::Index>(coordinates.size());
  q->resize(n);
  qd->resize(n);
  qdd->resize(n);
  for (Eigen::Index i = 0; i < n; ++i) coordinates[i].Evaluate(t, &(*q)[i], &(*qd)[i], &(*qdd)[i]);
}

Motion WalkMotion(const skeleton::Model& model, const WalkOptions& o) {
  if (!(o.cycle_s > 0.0)) throw Error::Usage("walk motion: cycle_s must be positive");
  Motion motion;
  motion.name = "walk";
  motion.coordinates.resize(model.coordinates.size());
  for (std::size_t i = 0; i < model.coordinates.size(); ++i) {
    motion.coordinates[i].offset = model.coordinates[i].default_value;
  }
  const double f = 1.0 / o.cycle_s;
  auto set = [&](const std::string& name) -> CoordinateTrajectory* {
    const int i = model.FindCoordinate(name);
    return i >= 0 ? &motion.coordinates[i] : nullptr;
  };
  for (int side = 0; side < 2; ++side) {
    const std::string s = side == 0 ? "_r" : "_l";
    const double phase = side == 0 ? 0.0 : 0.5;
    if (auto* tr = set("hip_flexion" + s)) SetHarmonics(tr, kHip, 1.0, phase, f);
    if (auto* tr = set("knee_angle" + s)) SetHarmonics(tr, kKneeFlexion, -1.0, phase, f);
    if (auto* tr = set("ankle_angle" + s)) SetHarmonics(tr, kAnkle, 1.0, phase, f);
    // Small frontal/transverse motions: hip adduction ±4°, rotation ±5°, subtalar ±3°.
    const double p = 2.0 * std::numbers::pi * phase;
    if (auto* tr = set("hip_adduction" + s)) SetSine(tr, 0.0, 4.0 * kDeg, 1, p + 0.3, f);
    if (auto* tr = set("hip_rotation" + s)) SetSine(tr, 0.0, 5.0 * kDeg, 1, p - 0.5, f);
    if (auto* tr = set("subtalar_angle" + s)) SetSine(tr, 0.0, 3.0 * kDeg, 1, p + 1.0, f);
  }
  if (auto* tr = set("pelvis_tilt")) SetSine(tr, -3.0 * kDeg, 2.0 * kDeg, 2, 0.2, f);
  if (auto* tr = set("pelvis_list")) SetSine(tr, 0.0, 3.0 * kDeg, 1, 0.0, f);
  if (auto* tr = set("pelvis_rotation")) {
    SetSine(tr, o.heading_deg * kDeg, 4.0 * kDeg, 1, 1.57, f);
  }
  if (auto* tr = set("lumbar_extension")) SetSine(tr, -2.0 * kDeg, 1.5 * kDeg, 2, 0.7, f);
  if (auto* tr = set("lumbar_bending")) SetSine(tr, 0.0, 2.0 * kDeg, 1, 3.14, f);
  if (auto* tr = set("lumbar_rotation")) SetSine(tr, 0.0, 3.0 * kDeg, 1, -1.57, f);

  // Pelvis height: from the model so that the lowest foot landmark is 2 cm above the floor at
  // the default pose, unless given.
  double height = o.standing_height_m;
  const int ty = model.FindCoordinate("pelvis_ty");
  if (height < 0.0 && ty >= 0) {
    Eigen::VectorXd q = model.DefaultCoordinates();
    q[ty] = 0.0;
    const Eigen::Matrix3Xd x = skeleton::ComputeMarkerPositions(model, q.data());
    double lowest = 1e300;
    for (Eigen::Index i = 0; i < x.cols(); ++i) lowest = std::min(lowest, x(1, i));
    height = lowest < 1e299 ? 0.02 - lowest : 0.9;
  }
  const double heading = o.heading_deg * kDeg;
  if (auto* tr = set("pelvis_tx")) {
    *tr = {};
    tr->offset = o.start_x_m;
    tr->rate = o.speed_m_s * std::cos(heading);
  }
  if (auto* tr = set("pelvis_tz")) {
    *tr = {};
    tr->offset = o.start_z_m;
    tr->rate = -o.speed_m_s * std::sin(heading);
  }
  if (auto* tr = set("pelvis_ty")) SetSine(tr, height, 0.015, 2, 1.0, f);

  // Every value must stay inside the coordinate ranges (sampled densely over 10 cycles).
  for (std::size_t i = 0; i < model.coordinates.size(); ++i) {
    const skeleton::Coordinate& c = model.coordinates[i];
    for (double t = 0.0; t < 10.0 * o.cycle_s; t += o.cycle_s / 200.0) {
      double q, qd, qdd;
      motion.coordinates[i].Evaluate(t, &q, &qd, &qdd);
      if (q < c.range_min - 1e-12 || q > c.range_max + 1e-12) {
        throw Error::Usage("walk motion leaves the range of coordinate '" + c.name + "' (" +
                           FormatNumber(q) + " at t = " + FormatNumber(t) + " s)");
      }
    }
  }
  return motion;
}

Motion ImpactMotion(const skeleton::Model& model, const WalkOptions& options, double impact_time_s,
                    double drop_m, double width_s) {
  if (!(width_s > 0.0)) throw Error::Usage("impact motion: width_s must be positive");
  Motion motion = WalkMotion(model, options);
  motion.name = "impact";
  auto add = [&](const std::string& name, double amplitude) {
    const int i = model.FindCoordinate(name);
    if (i >= 0) motion.coordinates[i].pulses.push_back({amplitude, impact_time_s, width_s});
  };
  add("pelvis_ty", -drop_m);
  add("knee_angle_r", -8.0 * kDeg);
  add("knee_angle_l", -8.0 * kDeg);
  add("hip_flexion_r", 4.0 * kDeg);
  add("hip_flexion_l", 4.0 * kDeg);
  return motion;
}

LandmarkTruth EvaluateLandmarks(const skeleton::Model& model, const Motion& motion,
                                const std::vector<double>& times) {
  if (motion.coordinates.size() != model.coordinates.size()) {
    throw Error::Usage("motion has " + std::to_string(motion.coordinates.size()) +
                       " coordinates, the model " + std::to_string(model.coordinates.size()));
  }
  const Eigen::Index nt = static_cast<Eigen::Index>(times.size());
  const Eigen::Index nm = static_cast<Eigen::Index>(model.markers.size());
  const Eigen::Index nc = static_cast<Eigen::Index>(model.coordinates.size());
  LandmarkTruth out;
  out.position.resize(nt, 3 * nm);
  out.velocity.resize(nt, 3 * nm);
  out.acceleration.resize(nt, 3 * nm);
  out.coordinates.resize(nt, nc);
  std::vector<Taylor2> q(nc);
  for (Eigen::Index f = 0; f < nt; ++f) {
    for (Eigen::Index c = 0; c < nc; ++c) {
      q[c] = EvalTaylor(motion.coordinates[c], times[f]);
      out.coordinates(f, c) = q[c].a;
    }
    const auto x = skeleton::ComputeMarkerPositions(model, q.data());
    for (Eigen::Index m = 0; m < nm; ++m) {
      for (int r = 0; r < 3; ++r) {
        out.position(f, 3 * m + r) = x(r, m).a;
        out.velocity(f, 3 * m + r) = x(r, m).d1;
        out.acceleration(f, 3 * m + r) = x(r, m).d2;
      }
    }
  }
  return out;
}

}  // namespace kt::synthetic
