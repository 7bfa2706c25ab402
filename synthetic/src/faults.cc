#include "kinetrace/synthetic/faults.h"

#include <charconv>
#include <cmath>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt::synthetic {
namespace {

struct KindInfo {
  const char* key;
  Fault::Kind kind;
  int values;  // number of numbers the key takes
};

constexpr KindInfo kKinds[] = {
    {"rotate_deg", Fault::Kind::kRotate, 1},
    {"translate_mm", Fault::Kind::kTranslate, 3},
    {"focal_pct", Fault::Kind::kFocal, 1},
    {"principal_px", Fault::Kind::kPrincipalPoint, 2},
    {"omit_distortion", Fault::Kind::kOmitDistortion, 1},
    {"bias_px", Fault::Kind::kBias, 2},
    {"time_offset_ms", Fault::Kind::kTimeOffset, 1},
    {"start_offset_s", Fault::Kind::kStartOffset, 1},
    {"calibration_start_offset_s", Fault::Kind::kCalibrationStartOffset, 1},
    {"fps_actual", Fault::Kind::kFpsActual, 1},
    {"drift_ppm", Fault::Kind::kDriftPpm, 1},
    {"noise_px", Fault::Kind::kPixelNoise, 1},
    {"drop", Fault::Kind::kDrop, 1},
    {"occlude", Fault::Kind::kOcclusion, 2},
    {"outliers", Fault::Kind::kOutliers, 1},
};

const KindInfo& Info(Fault::Kind kind) {
  for (const KindInfo& k : kKinds) {
    if (k.kind == kind) return k;
  }
  return kKinds[0];
}

double ParseNumber(const std::string& text, const std::string& spec) {
  double v = 0.0;
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v);
  if (text.empty() || r.ec != std::errc() || r.ptr != end || !std::isfinite(v)) {
    throw Error::Usage("fault '" + spec + "': '" + text + "' is not a number");
  }
  return v;
}

std::string Number(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

}  // namespace

bool Fault::IsSystematic() const {
  switch (kind) {
    case Kind::kRotate:
    case Kind::kTranslate:
    case Kind::kFocal:
    case Kind::kPrincipalPoint:
    case Kind::kOmitDistortion:
    case Kind::kBias:
    case Kind::kTimeOffset:
    case Kind::kStartOffset:
    case Kind::kCalibrationStartOffset:
    case Kind::kFpsActual:
    case Kind::kDriftPpm:
      return true;
    default:
      return false;
  }
}

std::optional<reconstruct::ErrorKind> Fault::ExpectedKind() const {
  using reconstruct::ErrorKind;
  switch (kind) {
    case Kind::kRotate:
    case Kind::kTranslate:
      return ErrorKind::kCameraPose;
    case Kind::kOmitDistortion:
      return ErrorKind::kDistortion;
    case Kind::kBias:
      return ErrorKind::kCameraBias;
    case Kind::kTimeOffset:
    case Kind::kStartOffset:
    case Kind::kFpsActual:
    case Kind::kDriftPpm:
      return ErrorKind::kTimeOffset;
    case Kind::kOutliers:
      return ErrorKind::kOutliers;
    case Kind::kPixelNoise:
      return ErrorKind::kCameraNoise;
    case Kind::kFocal:
    case Kind::kPrincipalPoint:
    case Kind::kDrop:
    case Kind::kOcclusion:
    case Kind::kCalibrationStartOffset:
      return std::nullopt;
  }
  return std::nullopt;
}

std::string Fault::Category() const {
  if (const auto expected = ExpectedKind()) return reconstruct::ToString(*expected);
  switch (kind) {
    case Kind::kFocal:
    case Kind::kPrincipalPoint:
      return "intrinsics";
    case Kind::kDrop:
      return "dropped_frames";
    case Kind::kOcclusion:
      return "occlusion";
    case Kind::kCalibrationStartOffset:
      return "calibration_timing";
    default:
      return "unknown";  // every other fault has an ExpectedKind
  }
}

Fault ParseFault(const std::string& spec) {
  // Split into key=value items; tokens without '=' continue the previous value.
  std::vector<std::pair<std::string, std::vector<std::string>>> items;
  std::stringstream ss(spec);
  std::string token;
  while (std::getline(ss, token, ',')) {
    const auto eq = token.find('=');
    if (eq == std::string::npos) {
      if (items.empty()) throw Error::Usage("fault '" + spec + "': expected key=value");
      items.back().second.push_back(token);
    } else {
      items.push_back({token.substr(0, eq), {token.substr(eq + 1)}});
    }
  }
  Fault f;
  f.spec = spec;
  bool have_kind = false;
  bool have_camera = false;
  for (const auto& [key, values] : items) {
    if (key == "camera") {
      if (values.size() != 1) throw Error::Usage("fault '" + spec + "': camera takes one number");
      const double c = ParseNumber(values[0], spec);
      if (c < 0 || c > 15 || c != std::floor(c)) {
        throw Error::Usage("fault '" + spec + "': camera must be an index 0…15");
      }
      f.camera = static_cast<int>(c);
      have_camera = true;
      continue;
    }
    if (key == "axis") {
      if (values.size() != 1 || values[0].size() != 1 || values[0].find_first_of("xyz") != 0) {
        throw Error::Usage("fault '" + spec + "': axis must be x, y or z");
      }
      f.axis = values[0][0];
      continue;
    }
    if (key == "segment") {
      if (values.size() != 1 || values[0].empty()) {
        throw Error::Usage("fault '" + spec + "': segment takes one name");
      }
      f.segment = values[0];
      continue;
    }
    const KindInfo* info = nullptr;
    for (const KindInfo& k : kKinds) {
      if (key == k.key) info = &k;
    }
    if (info == nullptr) throw Error::Usage("fault '" + spec + "': unknown key '" + key + "'");
    if (have_kind) throw Error::Usage("fault '" + spec + "': one fault per specification");
    if (static_cast<int>(values.size()) != info->values) {
      throw Error::Usage("fault '" + spec + "': " + key + " takes " + std::to_string(info->values) +
                         " number(s)");
    }
    have_kind = true;
    f.kind = info->kind;
    for (std::size_t i = 0; i < values.size(); ++i) f.value[i] = ParseNumber(values[i], spec);
  }
  if (!have_kind) throw Error::Usage("fault '" + spec + "': no fault given");
  if (f.kind != Fault::Kind::kOutliers && !have_camera) {
    throw Error::Usage("fault '" + spec + "': camera=N is required");
  }
  if ((f.kind == Fault::Kind::kDrop || f.kind == Fault::Kind::kOutliers) &&
      !(f.value[0] >= 0.0 && f.value[0] <= 0.5)) {
    throw Error::Usage("fault '" + spec + "': probability must be in [0, 0.5]");
  }
  if (f.kind == Fault::Kind::kPixelNoise && !(f.value[0] >= 0.0)) {
    throw Error::Usage("fault '" + spec + "': noise_px must be ≥ 0");
  }
  if (f.kind == Fault::Kind::kOcclusion && !(f.value[1] >= f.value[0])) {
    throw Error::Usage("fault '" + spec + "': occlude needs T0 ≤ T1");
  }
  if ((f.kind == Fault::Kind::kStartOffset || f.kind == Fault::Kind::kCalibrationStartOffset) &&
      !(std::abs(f.value[0]) <= 10.0)) {
    throw Error::Usage("fault '" + spec + "': " + Info(f.kind).key + " must be within ±10");
  }
  if (f.kind == Fault::Kind::kFpsActual && !(f.value[0] > 0.0)) {
    throw Error::Usage("fault '" + spec + "': fps_actual must be positive");
  }
  if (f.kind == Fault::Kind::kDriftPpm && !(std::abs(f.value[0]) <= 10000.0)) {
    throw Error::Usage("fault '" + spec + "': drift_ppm must be within ±10000");
  }
  if (f.kind == Fault::Kind::kFocal && !(std::abs(f.value[0]) < 50.0)) {
    throw Error::Usage("fault '" + spec + "': focal_pct must be within ±50");
  }
  return f;
}

std::string FaultSpec(const Fault& f) {
  std::string s;
  if (f.camera >= 0) s += "camera=" + std::to_string(f.camera) + ",";
  const KindInfo& info = Info(f.kind);
  s += info.key;
  s += "=";
  for (int i = 0; i < info.values; ++i) s += (i ? "," : "") + Number(f.value[i]);
  if (f.kind == Fault::Kind::kRotate && f.axis != 'y') s += std::string(",axis=") + f.axis;
  if (f.kind == Fault::Kind::kOcclusion && !f.segment.empty()) s += ",segment=" + f.segment;
  return s;
}

}  // namespace kt::synthetic
