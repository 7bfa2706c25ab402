// TunedAprilTagDetector: libapriltag 3.3 with its quad-threshold parameters exposed.
#include "kinetrace/calib/tuned_apriltag.h"

#include <cmath>
#include <cstddef>

#include "apriltag_families.h"
#include "kinetrace/core/error.h"

namespace kt::calib {
namespace {

constexpr double kOriginOffsetPx = internal::kAprilTagOriginOffsetPx;

}  // namespace

struct TunedAprilTagDetector::Impl {
  apriltag_detector_t* detector = nullptr;
  apriltag_family_t* family = nullptr;
  void (*destroy_family)(apriltag_family_t*) = nullptr;
  ~Impl() {
    if (detector != nullptr) apriltag_detector_destroy(detector);
    if (family != nullptr) destroy_family(family);
  }
};

TunedAprilTagDetector::TunedAprilTagDetector(const std::string& family,
                                             const TunedAprilTagOptions& options)
    : options_(options) {
  const internal::AprilTagFamilyFns* fam = internal::FindAprilTagFamily(family);
  if (fam == nullptr) throw Error::BadInput("", "unknown AprilTag family '" + family + "'");
  const AprilTagOptions& b = options.base;
  if (!(b.quad_decimate >= 1.0) || !std::isfinite(b.quad_decimate)) {
    throw Error::Usage("AprilTag quad_decimate must be ≥ 1");
  }
  if (b.nthreads < 1 || b.nthreads > 256) throw Error::Usage("AprilTag nthreads must be 1…256");
  if (options.min_white_black_diff < 0 || options.min_white_black_diff > 255) {
    throw Error::Usage("AprilTag min_white_black_diff must be 0…255");
  }
  if (options.min_cluster_pixels < 0) throw Error::Usage("AprilTag min_cluster_pixels must be ≥ 0");
  impl_ = std::make_unique<Impl>();
  impl_->destroy_family = fam->destroy;
  impl_->family = fam->create();
  impl_->detector = apriltag_detector_create();
  if (impl_->family == nullptr || impl_->detector == nullptr) {
    throw Error::Internal("libapriltag could not create the detector");
  }
  apriltag_detector_add_family(impl_->detector, impl_->family);
  impl_->detector->quad_decimate = static_cast<float>(b.quad_decimate);
  impl_->detector->nthreads = b.nthreads;
  impl_->detector->refine_edges = b.libapriltag_refine_edges;
  impl_->detector->qtp.min_white_black_diff = options.min_white_black_diff;
  impl_->detector->qtp.min_cluster_pixels = options.min_cluster_pixels;
}

TunedAprilTagDetector::~TunedAprilTagDetector() = default;
TunedAprilTagDetector::TunedAprilTagDetector(TunedAprilTagDetector&& other) noexcept = default;
TunedAprilTagDetector& TunedAprilTagDetector::operator=(TunedAprilTagDetector&& other) noexcept =
    default;

void TunedAprilTagDetector::set_quad_decimate(double quad_decimate) {
  if (!(quad_decimate >= 1.0) || !std::isfinite(quad_decimate)) {
    throw Error::Usage("AprilTag quad_decimate must be ≥ 1");
  }
  if (impl_ == nullptr) throw Error::Usage("TunedAprilTagDetector used after being moved from");
  options_.base.quad_decimate = quad_decimate;
  impl_->detector->quad_decimate = static_cast<float>(quad_decimate);
}

int TunedAprilTagDetector::cells_across() const {
  return impl_ != nullptr ? impl_->family->width_at_border : 0;
}

bool TunedAprilTagDetector::reversed_border() const {
  return impl_ != nullptr && impl_->family->reversed_border;
}

std::vector<TagDetection> TunedAprilTagDetector::Detect(const std::uint8_t* gray, int width,
                                                        int height, int stride) const {
  std::vector<TagDetection> out;
  if (impl_ == nullptr) throw Error::Usage("TunedAprilTagDetector used after being moved from");
  if (width <= 0 || height <= 0) return out;
  if (gray == nullptr) throw Error::Usage("TunedAprilTagDetector::Detect: null image buffer");
  if (stride < width) throw Error::Usage("TunedAprilTagDetector::Detect: stride < width");
  image_u8_t im{width, height, stride, const_cast<std::uint8_t*>(gray)};
  zarray_t* detections = apriltag_detector_detect(impl_->detector, &im);
  if (detections == nullptr) return out;
  const int n = zarray_size(detections);
  out.reserve(static_cast<std::size_t>(n));
  const bool refine = options_.base.refine_corners && !impl_->family->reversed_border;
  const int cells = impl_->family->width_at_border;
  for (int i = 0; i < n; ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(detections, i, &det);
    TagDetection t;
    t.id = det->id;
    t.hamming = det->hamming;
    t.decision_margin = det->decision_margin;
    for (int k = 0; k < 4; ++k) {
      t.corners[k] =
          Eigen::Vector2d(det->p[3 - k][0] - kOriginOffsetPx, det->p[3 - k][1] - kOriginOffsetPx);
    }
    t.centre = Eigen::Vector2d(det->c[0] - kOriginOffsetPx, det->c[1] - kOriginOffsetPx);
    if (refine) RefineTagCorners(gray, width, height, stride, cells, &t.corners);
    out.push_back(t);
  }
  apriltag_detections_destroy(detections);
  return out;
}

}  // namespace kt::calib
