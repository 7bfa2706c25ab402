#include "kinetrace/synthetic/score.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>

#include "kinetrace/core/error.h"
#include "kinetrace/core/io/calibration_toml.h"
#include "kinetrace/core/io/csv_table.h"
#include "kinetrace/core/io/marker_file.h"

namespace kt::synthetic {
namespace {

// RMS of the differences over the finite ones.
struct Rms {
  double sum = 0.0;
  long n = 0;
  void Add(double d) {
    if (std::isfinite(d)) {
      sum += d * d;
      ++n;
    }
  }
  double value() const {
    return n > 0 ? std::sqrt(sum / static_cast<double>(n))
                 : std::numeric_limits<double>::quiet_NaN();
  }
};

}  // namespace

CalibrationError CompareCalibration(const Rig& truth, const Rig& estimate,
                                    const std::string& estimate_file) {
  CalibrationError e;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const Camera& t = truth.camera(i);
    const Camera* c = nullptr;
    for (std::size_t k = 0; k < estimate.size(); ++k) {
      if (estimate.camera(k).name() == t.name()) c = &estimate.camera(k);
    }
    if (c == nullptr) throw Error::BadInput(estimate_file, "camera " + t.name() + " missing");
    e.focal_pct = std::max({e.focal_pct, 100.0 * std::abs(c->fx() / t.fx() - 1.0),
                            100.0 * std::abs(c->fy() / t.fy() - 1.0)});
    e.principal_px = std::max(e.principal_px, std::hypot(c->cx() - t.cx(), c->cy() - t.cy()));
    const Eigen::AngleAxisd d(c->rotation() * t.rotation().transpose());
    e.rotation_deg = std::max(e.rotation_deg, d.angle() * 180.0 / std::numbers::pi);
    e.position_mm = std::max(e.position_mm, 1000.0 * (c->Centre() - t.Centre()).norm());
  }
  return e;
}

PositionScore PositionRms(const MarkerTrajectories& truth, const MarkerTrajectories& estimate,
                          Samples which, const MarkerTrajectories* raw) {
  Rms rms;
  long total = 0;
  std::map<std::string, std::size_t> index;
  for (std::size_t m = 0; m < truth.num_markers(); ++m) index[truth.marker_names()[m]] = m;
  const std::size_t nf = std::min(truth.num_frames(), estimate.num_frames());
  for (std::size_t m = 0; m < estimate.num_markers(); ++m) {
    const auto it = index.find(estimate.marker_names()[m]);
    if (it == index.end()) continue;
    for (std::size_t f = 0; f < nf; ++f) {
      ++total;
      if (!estimate.valid(f, m) || !truth.valid(f, it->second)) continue;
      if (which != Samples::kAll && raw != nullptr) {
        const bool in_raw = m < raw->num_markers() && f < raw->num_frames() && raw->valid(f, m);
        if (in_raw != (which == Samples::kRawValid)) continue;
      }
      const Eigen::Vector3d d = estimate.position(f, m) - truth.position(f, it->second);
      for (int a = 0; a < 3; ++a) rms.Add(d[a]);
    }
  }
  PositionScore s;
  s.valid_fraction = total > 0 ? static_cast<double>(rms.n / 3) / total : 0.0;
  s.samples = rms.n / 3;
  s.rms_m = rms.n > 0 ? rms.value() * std::sqrt(3.0) : std::numeric_limits<double>::quiet_NaN();
  return s;
}

DerivativeScore DerivativeRms(const Table& truth, const Table& estimate) {
  Rms v, a;
  const auto rows = std::min(truth.values.rows(), estimate.values.rows());
  for (std::size_t c = 1; c < estimate.column_labels.size(); ++c) {
    const std::string& label = estimate.column_labels[c];
    const bool is_v = label.size() > 3 && label.compare(label.size() - 3, 2, "_v") == 0;
    const bool is_a = label.size() > 3 && label.compare(label.size() - 3, 2, "_a") == 0;
    if (!is_v && !is_a) continue;
    const auto tc = truth.FindColumn(label);
    if (!tc) continue;
    for (Eigen::Index r = 0; r < rows; ++r) {
      const double d = estimate.values(r, static_cast<Eigen::Index>(c)) -
                       truth.values(r, static_cast<Eigen::Index>(*tc));
      (is_v ? v : a).Add(d);
    }
  }
  return {v.value() * std::sqrt(3.0), a.value() * std::sqrt(3.0)};
}

CoordinateScore CoordinateRms(const skeleton::Model& model, const Table& truth,
                              const Table& estimate) {
  Rms rot, tr;
  CoordinateScore s;
  double worst_rms = 0.0;
  const auto rows = std::min(truth.values.rows(), estimate.values.rows());
  for (const skeleton::Coordinate& c : model.coordinates) {
    const auto ti = truth.FindColumn(c.name), ei = estimate.FindColumn(c.name);
    if (!ti || !ei) continue;
    const bool is_rot = c.type == skeleton::Coordinate::Type::kRotational;
    Rms one;
    for (Eigen::Index r = 0; r < rows; ++r) {
      const double d = estimate.values(r, static_cast<Eigen::Index>(*ei)) -
                       truth.values(r, static_cast<Eigen::Index>(*ti));
      (is_rot ? rot : tr).Add(d);
      one.Add(d);
    }
    if (is_rot && one.value() > worst_rms) {
      worst_rms = one.value();
      std::ostringstream os;
      os << c.name << " " << std::fixed << std::setprecision(2) << worst_rms << "°";
      s.worst = os.str();
    }
  }
  s.rotation_deg = rot.value();
  s.translation_m = tr.value();
  return s;
}

RunScores ScoreRun(const skeleton::Model& model, const std::string& session_dir,
                   const RunOutputFiles& outputs) {
  const std::string truth_dir = session_dir + "/truth/";
  RunScores s;
  s.calibration = CompareCalibration(ReadCalibrationToml(session_dir + "/calibration_true.toml"),
                                     ReadCalibrationToml(outputs.calibration), outputs.calibration);
  const MarkerTrajectories truth = ReadMarkerFile(truth_dir + "landmarks.c3d").data;
  const MarkerTrajectories raw = ReadMarkerFile(outputs.landmarks_raw).data;
  s.raw = PositionRms(truth, raw);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  s.smoothed = s.smoothed_on_raw = s.bridged = PositionScore{nan, 0.0, 0};
  if (!outputs.landmarks_smoothed.empty()) {
    const MarkerTrajectories smoothed = ReadMarkerFile(outputs.landmarks_smoothed).data;
    s.smoothed = PositionRms(truth, smoothed);
    s.smoothed_on_raw = PositionRms(truth, smoothed, Samples::kRawValid, &raw);
    s.bridged = PositionRms(truth, smoothed, Samples::kRawMissing, &raw);
  }
  if (!outputs.derivatives.empty()) {
    s.derivatives = DerivativeRms(ReadCsvTable(truth_dir + "derivatives.csv"),
                                  ReadCsvTable(outputs.derivatives));
  }
  if (!outputs.coordinates.empty()) {
    s.coordinates =
        CoordinateRms(model, ReadMot(truth_dir + "coordinates.mot"), ReadMot(outputs.coordinates));
  }
  return s;
}

}  // namespace kt::synthetic
