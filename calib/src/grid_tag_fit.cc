// FitGridTag: AprilGrid tags refined with TagTemplateRefiner (see grid_tag_fit.h).
#include "grid_tag_fit.h"

#include <limits>

#include <optional>
#include <string>

namespace kt::calib::internal {
namespace {

// One refiner per thread and family (building the code book's patterns costs ≈ 1 ms); null for a
// family the refiner does not model (reversed borders).
const vision::TagTemplateRefiner* CachedRefiner(const std::string& family) {
  struct Entry {
    std::string family;
    bool built = false;
    std::optional<vision::TagTemplateRefiner> refiner;
  };
  thread_local Entry e;
  if (!e.built || e.family != family) {
    e.refiner.reset();
    e.family = family;
    e.built = true;
    if (vision::TagTemplateRefiner::Supports(family)) {
      vision::TemplateRefineOptions o;
      o.grid_gap_squares = true;
      // The corner-square check is off: a board tag's corners are X-junctions with the gap
      // squares, fitted as such, and the corners near the lens's edge carry its distortion.
      o.min_corner_rms_ratio = std::numeric_limits<double>::infinity();
      // Started from X-junction corners, which on steep views can be 1.5–2.5 px off at one
      // corner while the other three are good: the fit (held by the whole pattern) moves them
      // back. Wrong fits (caught on a neighbouring edge) moved corners 3–6 px. The RMS limit
      // stays the refiner's (12 % of the contrast), which leaves room for noisier cameras: good
      // fits of the rendered boards leave 2.5–3.6 DN at 200 DN contrast (noise 2 DN), and a
      // 3 % limit rejected one more wrong fit (of ≈ 1 390, bench/board_corner_table.cc) but
      // would reject every tag of a camera with 6 DN of noise.
      o.max_corner_shift_px = 3.0;
      o.reject_cut_by_border = false;
      e.refiner.emplace(family, o);
    }
  }
  return e.refiner ? &*e.refiner : nullptr;
}

}  // namespace

vision::TemplateFitOutcome FitGridTag(const cv::Mat& gray, const Board& board, int tag_id,
                                      std::array<Eigen::Vector2d, 4>* corners) {
  const vision::TagTemplateRefiner* refiner = CachedRefiner(board.family);
  if (refiner == nullptr || gray.type() != CV_8UC1 || gray.empty() || tag_id < 0 ||
      tag_id >= refiner->codes()) {
    return vision::TemplateFitOutcome::kKept;
  }
  // The gap squares cover the ring's corner cells only when the gap is at least one cell wide.
  if (board.tag_spacing * refiner->pattern(tag_id).width_at_border < 1.0) {
    return vision::TemplateFitOutcome::kKept;
  }
  return refiner->RefineDetection(gray.data, gray.cols, gray.rows, static_cast<int>(gray.step),
                                  tag_id, corners);
}

}  // namespace kt::calib::internal
