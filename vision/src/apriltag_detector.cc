// AprilTagDetector: libapriltag 3.3 behind OpenCV's pixel convention and our corner order.

#include <Eigen/Dense>
#include <cmath>
#include <cstddef>
#include <utility>

#include "apriltag_families.h"
#include "kinetrace/core/error.h"
#include "kinetrace/vision/apriltag_detector.h"
#include "kinetrace/vision/detection_sharpening.h"

namespace kt::vision {
namespace {

constexpr double kApriltagOffsetPx = internal::kAprilTagOriginOffsetPx;

// Bilinear intensity at (x, y) (OpenCV convention); the caller keeps (x, y) inside the image.
double Bilinear(const std::uint8_t* g, int stride, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  const std::uint8_t* r0 = g + static_cast<std::ptrdiff_t>(y0) * stride + x0;
  const std::uint8_t* r1 = r0 + stride;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
}

// A line n·p = c with |n| = 1.
struct Line {
  Eigen::Vector2d n;
  double c;
};

// Total-least-squares line through points.
Line FitLine(const std::vector<Eigen::Vector2d>& pts) {
  Eigen::Vector2d m = Eigen::Vector2d::Zero();
  for (const auto& p : pts) m += p;
  m /= static_cast<double>(pts.size());
  double sxx = 0, sxy = 0, syy = 0;
  for (const auto& p : pts) {
    const Eigen::Vector2d d = p - m;
    sxx += d.x() * d.x();
    sxy += d.x() * d.y();
    syy += d.y() * d.y();
  }
  // Normal = eigenvector of the smaller eigenvalue of [[sxx, sxy], [sxy, syy]].
  const double theta = 0.5 * std::atan2(2 * sxy, sxx - syy);  // direction of the major axis
  const Eigen::Vector2d n(-std::sin(theta), std::cos(theta));
  return {n, n.dot(m)};
}

}  // namespace

bool RefineTagCorners(const std::uint8_t* gray, int width, int height, int stride, int cells_across,
                      std::array<Eigen::Vector2d, 4>* corners) {
  if (gray == nullptr || corners == nullptr || width < 4 || height < 4 || stride < width ||
      cells_across < 3) {
    return false;
  }
  const std::array<Eigen::Vector2d, 4>& c = *corners;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double perimeter = 0.0;
  for (int k = 0; k < 4; ++k) {
    if (!c[k].allFinite()) return false;
    centre += 0.25 * c[k];
    perimeter += (c[(k + 1) % 4] - c[k]).norm();
  }
  const double cell = perimeter / 4.0 / cells_across;
  // Profile half-length: inside the 1-cell black border and beyond the blur.
  const double half = std::min(3.0, 0.8 * cell);
  if (half < 1.0) return false;
  constexpr double kStep = 0.25;
  const int n_prof = 2 * static_cast<int>(std::round(half / kStep)) + 1;
  std::vector<double> prof(static_cast<std::size_t>(n_prof));
  std::array<Line, 4> lines;
  std::vector<Eigen::Vector2d> pts;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d a = c[k], b = c[(k + 1) % 4];
    const double len = (b - a).norm();
    if (len < 4.0) return false;
    const Eigen::Vector2d dir = (b - a) / len;
    Eigen::Vector2d nrm(dir.y(), -dir.x());
    if (nrm.dot(0.5 * (a + b) - centre) < 0) nrm = -nrm;  // outward: black → white
    pts.clear();
    const int samples = std::max(4, static_cast<int>(0.7 * len));
    for (int i = 0; i < samples; ++i) {
      const double t = 0.15 + 0.7 * (i + 0.5) / samples;
      const Eigen::Vector2d p0 = a + t * (b - a);
      bool ok = true;
      for (int j = 0; j < n_prof && ok; ++j) {
        const Eigen::Vector2d q = p0 + (-half + j * kStep) * nrm;
        if (!(q.x() >= 0.0 && q.y() >= 0.0 && q.x() < width - 1.0 && q.y() < height - 1.0)) {
          ok = false;
          break;
        }
        prof[j] = Bilinear(gray, stride, q.x(), q.y());
      }
      if (!ok) continue;
      const double lo = prof.front(), hi = prof.back();
      if (hi - lo < 15.0) continue;  // no clear dark → bright edge here
      const double mid = 0.5 * (lo + hi);
      // The crossing nearest the profile centre.
      double best = 1e9;
      for (int j = 0; j + 1 < n_prof; ++j) {
        if ((prof[j] - mid) * (prof[j + 1] - mid) <= 0.0 && prof[j + 1] != prof[j]) {
          const double f = (mid - prof[j]) / (prof[j + 1] - prof[j]);
          const double d = -half + (j + f) * kStep;
          if (std::abs(d) < std::abs(best)) best = d;
        }
      }
      if (best < 1e8) pts.push_back(p0 + best * nrm);
    }
    if (pts.size() < 4) return false;
    Line line = FitLine(pts);
    // Drop outliers once and refit.
    std::size_t kept = 0;
    for (const auto& p : pts) {
      if (std::abs(line.n.dot(p) - line.c) <= 0.75) pts[kept++] = p;
    }
    pts.resize(kept);
    if (pts.size() < 4) return false;
    lines[k] = FitLine(pts);
  }
  std::array<Eigen::Vector2d, 4> out;
  for (int k = 0; k < 4; ++k) {
    // Corner k joins side k − 1 (corner k − 1 → k) and side k (corner k → k + 1).
    const Line& l1 = lines[(k + 3) % 4];
    const Line& l2 = lines[k];
    Eigen::Matrix2d A;
    A << l1.n.x(), l1.n.y(), l2.n.x(), l2.n.y();
    const double det = A.determinant();
    if (std::abs(det) < 1e-6) return false;
    out[k] = A.inverse() * Eigen::Vector2d(l1.c, l2.c);
    if ((out[k] - c[k]).norm() > half) return false;
  }
  *corners = out;
  return true;
}

struct AprilTagDetector::Impl {
  apriltag_detector_t* detector = nullptr;
  apriltag_family_t* family = nullptr;
  void (*destroy_family)(apriltag_family_t*) = nullptr;

  ~Impl() {
    if (detector != nullptr) apriltag_detector_destroy(detector);
    if (family != nullptr) destroy_family(family);
  }
};

AprilTagDetector::AprilTagDetector(const std::string& family, const AprilTagOptions& options)
    : family_(family), options_(options) {
  const double quad_decimate = options.quad_decimate;
  const int threads = options.threads;
  const internal::AprilTagFamilyFns* fns = internal::FindFamilyFns(family);
  if (fns == nullptr) {
    throw Error::BadInput("", "unknown AprilTag family '" + family + "'");
  }
  if (!(quad_decimate >= 1.0) || !std::isfinite(quad_decimate)) {
    throw Error::Usage("AprilTag quad_decimate must be ≥ 1");
  }
  if (threads < 1 || threads > 256) throw Error::Usage("AprilTag threads must be 1…256");
  if (options.min_white_black_diff < 0 || options.min_white_black_diff > 255) {
    throw Error::Usage("AprilTag min_white_black_diff must be 0…255");
  }
  if (options.min_cluster_pixels < 0) throw Error::Usage("AprilTag min_cluster_pixels must be ≥ 0");
  if (options.max_bits_corrected < 0 || options.max_bits_corrected > 3) {
    throw Error::Usage("AprilTag max_bits_corrected must be 0…3");
  }
  if (!(options.sharpening >= 0.0 && options.sharpening <= 16.0)) {
    throw Error::Usage("AprilTag sharpening must be 0…16");
  }
  impl_ = std::make_unique<Impl>();
  impl_->destroy_family = fns->destroy;
  impl_->family = fns->create();
  impl_->detector = apriltag_detector_create();
  if (impl_->family == nullptr || impl_->detector == nullptr) {
    throw Error::Internal("libapriltag could not create the detector");
  }
  apriltag_detector_add_family_bits(impl_->detector, impl_->family, options.max_bits_corrected);
  impl_->detector->quad_decimate = static_cast<float>(quad_decimate);
  impl_->detector->nthreads = threads;
  impl_->detector->refine_edges = options.libapriltag_refine_edges;
  impl_->detector->qtp.min_white_black_diff = options.min_white_black_diff;
  impl_->detector->qtp.min_cluster_pixels = options.min_cluster_pixels;
}

void AprilTagDetector::set_quad_decimate(double quad_decimate) {
  if (!(quad_decimate >= 1.0) || !std::isfinite(quad_decimate)) {
    throw Error::Usage("AprilTag quad_decimate must be ≥ 1");
  }
  if (impl_ == nullptr) throw Error::Usage("AprilTagDetector used after being moved from");
  options_.quad_decimate = quad_decimate;
  impl_->detector->quad_decimate = static_cast<float>(quad_decimate);
}

int AprilTagDetector::cells_across() const {
  return impl_ != nullptr ? impl_->family->width_at_border : 0;
}

bool AprilTagDetector::reversed_border() const {
  return impl_ != nullptr && impl_->family->reversed_border;
}

AprilTagDetector::~AprilTagDetector() = default;
AprilTagDetector::AprilTagDetector(AprilTagDetector&& other) noexcept = default;
AprilTagDetector& AprilTagDetector::operator=(AprilTagDetector&& other) noexcept = default;

std::vector<TagDetection> AprilTagDetector::DetectPrepared(const std::uint8_t* image, int width,
                                                           int height, int stride) const {
  std::vector<TagDetection> out;
  if (impl_ == nullptr) throw Error::Usage("AprilTagDetector used after being moved from");
  if (width <= 0 || height <= 0) return out;
  if (image == nullptr) throw Error::Usage("AprilTagDetector::Detect: null image buffer");
  if (stride < width) throw Error::Usage("AprilTagDetector::Detect: stride < width");
  // libapriltag only reads the buffer; image_u8_t's pointer is non-const.
  image_u8_t im{width, height, stride, const_cast<std::uint8_t*>(image)};
  zarray_t* detections = apriltag_detector_detect(impl_->detector, &im);
  if (detections == nullptr) return out;
  const int n = zarray_size(detections);
  out.reserve(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(detections, i, &det);
    TagDetection t;
    t.id = det->id;
    t.hamming = det->hamming;
    t.decision_margin = det->decision_margin;
    // libapriltag's p[] runs bottom-left, bottom-right, top-right, top-left of the upright tag.
    for (int k = 0; k < 4; ++k) {
      t.corners[k] = Eigen::Vector2d(det->p[3 - k][0] - kApriltagOffsetPx,
                                     det->p[3 - k][1] - kApriltagOffsetPx);
    }
    t.centre = Eigen::Vector2d(det->c[0] - kApriltagOffsetPx, det->c[1] - kApriltagOffsetPx);
    out.push_back(t);
  }
  apriltag_detections_destroy(detections);
  return out;
}

std::vector<TagDetection> AprilTagDetector::Detect(const std::uint8_t* gray, int width, int height,
                                                   int stride) const {
  if (impl_ == nullptr) throw Error::Usage("AprilTagDetector used after being moved from");
  if (width <= 0 || height <= 0) return {};
  if (gray == nullptr) throw Error::Usage("AprilTagDetector::Detect: null image buffer");
  if (stride < width) throw Error::Usage("AprilTagDetector::Detect: stride < width");
  std::vector<TagDetection> out;
  if (options_.sharpening > 0.0) {
    std::vector<std::uint8_t> sharpened;
    SharpenForDetection(gray, width, height, stride, 0, 0, width, height, options_.sharpening,
                        &sharpened);
    out = DetectPrepared(sharpened.data(), width, height, width);
  } else {
    out = DetectPrepared(gray, width, height, stride);
  }
  if (options_.refine_corners && !impl_->family->reversed_border) {
    const int cells = impl_->family->width_at_border;
    for (TagDetection& t : out) RefineTagCorners(gray, width, height, stride, cells, &t.corners);
  }
  return out;
}

}  // namespace kt::vision
