// Board detection: AprilGrid (libapriltag), ChArUco (OpenCV 4.6 aruco) and chessboards (OpenCV
// calib3d), all converted to OpenCV's pixel convention and validated with a board homography.
#include "kinetrace/calib/detection.h"

#include "calib_internal.h"
#include "grid_tag_fit.h"
#include "kinetrace/calib/aruco_dictionary.h"

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <utility>

#include "kinetrace/core/error.h"

namespace kt::calib {
namespace {

// interpolateCornersCharuco (OpenCV 4.6) reports corners this much too far right and down
// (measured on synthetic boards, see detection_test.cc).
constexpr double kCharucoOffsetPx = 0.5;

struct Candidate {
  int id;
  Eigen::Vector2d plane;  // board frame (m)
  Eigen::Vector2d pixel;
};

// Drops the worst corner while its homography residual exceeds max(max_px, 4 × the median
// residual), refitting after each: lens distortion bends the whole board smoothly (large but
// similar residuals everywhere), a misplaced corner stands out alone. Returns the final RMS (NaN
// when fewer than 4 corners remain).
double PruneByHomography(std::vector<Candidate>* c, double max_px) {
  std::vector<Eigen::Vector2d> plane, pixels;
  std::vector<double> res, sorted;
  while (c->size() >= 4) {
    plane.clear();
    pixels.clear();
    for (const Candidate& k : *c) {
      plane.push_back(k.plane);
      pixels.push_back(k.pixel);
    }
    const double rms = FitHomographyRms(plane, pixels, &res);
    if (!std::isfinite(rms)) return rms;
    sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = std::max(max_px, 4.0 * sorted[sorted.size() / 2]);
    const auto worst = std::max_element(res.begin(), res.end());
    if (*worst <= limit) return rms;
    c->erase(c->begin() + (worst - res.begin()));
  }
  return std::numeric_limits<double>::quiet_NaN();
}

std::optional<BoardObservation> Finish(std::vector<Candidate> c, int markers, int min_corners,
                                       double max_rms, const cv::Mat& gray) {
  // A corner of a marker cut by the image border can be extrapolated beyond it: not observed.
  const double x_max = gray.cols - 0.5, y_max = gray.rows - 0.5;
  std::erase_if(c, [&](const Candidate& k) {
    return !(k.pixel.x() >= -0.5 && k.pixel.y() >= -0.5 && k.pixel.x() <= x_max &&
             k.pixel.y() <= y_max);
  });
  if (static_cast<int>(c.size()) < std::max(min_corners, 4)) return std::nullopt;
  const double rms = PruneByHomography(&c, max_rms);
  if (!std::isfinite(rms) || rms > max_rms) return std::nullopt;
  if (static_cast<int>(c.size()) < std::max(min_corners, 4)) return std::nullopt;
  std::sort(c.begin(), c.end(), [](const Candidate& a, const Candidate& b) { return a.id < b.id; });
  BoardObservation obs;
  obs.homography_rms_px = rms;
  obs.markers_detected = markers;
  obs.corner_ids.reserve(c.size());
  obs.pixels.reserve(c.size());
  for (const Candidate& k : c) {
    obs.corner_ids.push_back(k.id);
    obs.pixels.push_back(k.pixel);
  }
  return obs;
}

std::map<int, Eigen::Vector2d> CornerPositions(const Board& board) {
  std::map<int, Eigen::Vector2d> m;
  for (const Board::Corner& c : board.Corners()) m[c.id] = c.position.head<2>();
  return m;
}

// Refines one corner with cv::cornerSubPix; half window `hw` px.
void RefineCorners(const cv::Mat& gray, std::vector<cv::Point2f>* pts, int hw) {
  if (pts->empty() || hw < 1) return;
  cv::cornerSubPix(gray, *pts, cv::Size(hw, hw), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 1e-4));
}

// cornerSubPix half window: the option, or (0) a tenth of the feature size `edge` (px), 2…15 px;
// never beyond `limit` (px), the distance to the next edge.
int HalfWindow(const DetectionOptions& o, double edge, double limit) {
  const int wanted = o.refine_half_window_px > 0
                         ? o.refine_half_window_px
                         : std::clamp(static_cast<int>(std::lround(0.1 * edge)), 2, 15);
  return std::min(wanted, static_cast<int>(std::floor(limit)));
}

bool Inside(const cv::Mat& gray, const Eigen::Vector2d& p, double margin) {
  return p.x() >= margin && p.y() >= margin && p.x() <= gray.cols - 1 - margin &&
         p.y() <= gray.rows - 1 - margin;
}

// ---- AprilGrid ----

// One cached libapriltag detector per thread (creating a tag36h11 family and its decode table
// costs milliseconds). Corners come unrefined; DetectAprilGrid refines them itself.
const vision::AprilTagDetector& CachedDetector(const std::string& family,
                                               const vision::AprilTagOptions& options) {
  struct Entry {
    std::string family;
    vision::AprilTagOptions options;
    std::optional<vision::AprilTagDetector> detector;
  };
  thread_local Entry e;
  vision::AprilTagOptions o = options;
  o.refine_corners = false;
  if (!e.detector || e.family != family || e.options.quad_decimate != o.quad_decimate ||
      e.options.threads != o.threads ||
      e.options.libapriltag_refine_edges != o.libapriltag_refine_edges ||
      e.options.min_white_black_diff != o.min_white_black_diff ||
      e.options.min_cluster_pixels != o.min_cluster_pixels ||
      e.options.max_bits_corrected != o.max_bits_corrected ||
      e.options.sharpening != o.sharpening) {
    e.detector.reset();
    e.detector.emplace(family, o);
    e.family = family;
    e.options = o;
  }
  return *e.detector;
}

// Refines a grid tag's corners on the full-resolution image; false when it could not.
bool RefineGridTag(const cv::Mat& gray, const Board& board, const DetectionOptions& o, int cells,
                   std::array<Eigen::Vector2d, 4>* px) {
  if (!o.apriltag_corner_subpix) {
    return vision::RefineTagCorners(gray.data, gray.cols, gray.rows, static_cast<int>(gray.step),
                                    cells, px);
  }
  // X-junctions with the gap squares: the window must stay inside the tag's black border cell
  // and the gap square.
  const auto& c = *px;
  const double edge = 0.25 * ((c[1] - c[0]).norm() + (c[2] - c[1]).norm() + (c[3] - c[2]).norm() +
                              (c[0] - c[3]).norm());
  const double cell = edge / cells;
  const double limit = 0.9 * std::min(cell, edge * board.tag_spacing);
  const int hw = HalfWindow(o, edge, limit);
  if (hw < 2) return false;
  for (const auto& p : c) {
    if (!Inside(gray, p, hw + 2)) return false;
  }
  std::vector<cv::Point2f> pts;
  for (const auto& p : c) pts.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
  RefineCorners(gray, &pts, hw);
  std::array<Eigen::Vector2d, 4> r;
  for (int k = 0; k < 4; ++k) {
    r[k] = Eigen::Vector2d(pts[k].x, pts[k].y);
    if (!((r[k] - c[k]).norm() < 0.5 * hw + 1.0)) return false;
  }
  *px = r;
  return true;
}

// The image region (x0, y0, x1, y1; half-open) in which the plain pass looks for the board's
// missing tags: the bounding box of their quads projected through the homography of the tags
// found, each grown by its own edge length (libapriltag's threshold needs the white margin round
// a tag), clipped to the image. Missing tags that stick out of the image are left out. Empty
// (x0 >= x1) when no missing tag lies in the image, e.g. a board partly outside it; the whole
// image when the homography fails.
std::array<int, 4> MissingTagRegion(
    const Board& board, const std::map<int, std::optional<std::array<Eigen::Vector2d, 4>>>& found,
    const std::map<int, Eigen::Vector2d>& positions, int width, int height) {
  const std::array<int, 4> whole{0, 0, width, height};
  std::vector<Eigen::Vector2d> plane, pixels;
  for (const auto& [local, corners] : found) {
    if (!corners) continue;
    for (int k = 0; k < 4; ++k) {
      plane.push_back(positions.at(4 * local + k));
      pixels.push_back((*corners)[k]);
    }
  }
  const std::optional<Eigen::Matrix3d> H = internal::PlaneHomography(plane, pixels);
  if (!H) return whole;
  double x0 = width, y0 = height, x1 = 0.0, y1 = 0.0;
  for (int local = 0; local < board.rows * board.cols; ++local) {
    if (found.count(local) != 0) continue;
    Eigen::Vector2d lo(std::numeric_limits<double>::infinity(),
                       std::numeric_limits<double>::infinity());
    Eigen::Vector2d hi = -lo;
    std::array<Eigen::Vector2d, 4> quad;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d q = *H * positions.at(4 * local + k).homogeneous();
      // A corner at or behind the horizon of the plane: the extrapolation is meaningless.
      if (!(q.z() > 0.0)) return whole;
      quad[k] = q.hnormalized();
      lo = lo.cwiseMin(quad[k]);
      hi = hi.cwiseMax(quad[k]);
    }
    double edge = 0.0;
    for (int k = 0; k < 4; ++k) edge = std::max(edge, (quad[(k + 1) % 4] - quad[k]).norm());
    if (!lo.allFinite() || !hi.allFinite() || !std::isfinite(edge)) return whole;
    // libapriltag finds only whole tags: skip one that sticks out of the image by more than half
    // its edge (the slack allows for the lens distortion the homography ignores).
    const double slack = 0.5 * edge;
    if (lo.x() < -slack || lo.y() < -slack || hi.x() > width - 1 + slack ||
        hi.y() > height - 1 + slack) {
      continue;
    }
    lo.array() -= edge;
    hi.array() += edge;
    x0 = std::min(x0, lo.x());
    y0 = std::min(y0, lo.y());
    x1 = std::max(x1, hi.x());
    y1 = std::max(y1, hi.y());
  }
  if (x0 >= x1 || y0 >= y1) return {0, 0, 0, 0};
  return {std::max(0, static_cast<int>(std::floor(x0))),
          std::max(0, static_cast<int>(std::floor(y0))),
          std::min(width, static_cast<int>(std::ceil(x1)) + 1),
          std::min(height, static_cast<int>(std::ceil(y1)) + 1)};
}

std::optional<BoardObservation> DetectAprilGrid(const Board& board, const cv::Mat& gray,
                                                const DetectionOptions& o) {
  const vision::AprilTagDetector& det = CachedDetector(board.family, o.apriltag);
  const int cells = det.cells_across();
  const bool can_refine = o.refine_corners && !det.reversed_border();
  const int n_tags = board.rows * board.cols;
  const std::map<int, Eigen::Vector2d> positions = CornerPositions(board);
  // Tag id → corners; an id seen twice in a pass is ambiguous and dropped. Tags of a pass that
  // needs refinement whose refinement fails stay unfound (a later pass may find them).
  std::map<int, std::optional<std::array<Eigen::Vector2d, 4>>> found;
  auto collect = [&](const std::vector<vision::TagDetection>& tags, const Eigen::Vector2d& offset,
                     bool needs_refinement) {
    std::map<int, std::optional<std::array<Eigen::Vector2d, 4>>> pass;
    for (const vision::TagDetection& t : tags) {
      const int local = t.id - board.first_id;
      if (local < 0 || local >= n_tags || found.count(local) != 0) continue;
      std::array<Eigen::Vector2d, 4> corners = t.corners;
      for (Eigen::Vector2d& p : corners) p += offset;
      auto [it, fresh] = pass.emplace(local, corners);
      if (!fresh) it->second.reset();
    }
    for (auto& [local, corners] : pass) {
      if (corners && (can_refine || needs_refinement)) {
        if (!RefineGridTag(gray, board, o, cells, &*corners) && needs_refinement) continue;
      }
      found.emplace(local, corners);
    }
  };
  auto detect = [&](const vision::AprilTagDetector& d, const cv::Mat& image,
                    const std::array<int, 4>& r, bool needs_refinement) {
    const cv::Mat roi = image(cv::Rect(r[0], r[1], r[2] - r[0], r[3] - r[1]));
    collect(d.Detect(roi.data, roi.cols, roi.rows, static_cast<int>(roi.step)),
            Eigen::Vector2d(r[0], r[1]), needs_refinement);
  };
  const std::array<int, 4> whole{0, 0, gray.cols, gray.rows};
  if (!can_refine) {
    detect(det, gray, whole, false);
  } else {
    // libapriltag segments thresholded regions: where Kalibr's gap squares touch a tag's corner
    // diagonally, the black regions often merge and the tag is lost. On the image with white
    // dilated by one pixel (black shrinks, the touching corners separate) it finds ~99 % of the
    // tags, and the textured background's fine detail no longer forms candidate quads (3–4×
    // faster than the plain image on the demo's footage). Its corners are 1–1.5 px inside and
    // are only kept once refined on the original.
    cv::Mat dilated;
    cv::dilate(gray, dilated, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3)));
    detect(det, dilated, whole, true);
    // The plain image adds small, distant tags that the dilation erodes away: only where the
    // board's missing tags can be when some were found, on the whole image when none were (a
    // pass at quad decimation 2 as a cheap test for any board tag there lost 640×480 views
    // that the full pass finds).
    std::array<int, 4> region{0, 0, 0, 0};
    const auto n_found = std::count_if(found.begin(), found.end(),
                                       [](const auto& tag) { return tag.second.has_value(); });
    if (n_found == 0) {
      region = whole;
    } else if (static_cast<int>(found.size()) < n_tags) {  // (ambiguous ids are not missing)
      region = MissingTagRegion(board, found, positions, gray.cols, gray.rows);
    }
    if (region[0] < region[2] && region[1] < region[3]) detect(det, gray, region, false);
  }
  std::vector<Candidate> c;
  int markers = 0;
  for (auto& [local, corners] : found) {
    if (!corners) continue;
    if (o.apriltag_template_fit && can_refine &&
        internal::FitGridTag(gray, board, board.first_id + local, &*corners) ==
            vision::TemplateFitOutcome::kRejected) {
      continue;
    }
    ++markers;
    for (int k = 0; k < 4; ++k) {
      const int id = 4 * local + k;
      c.push_back({id, positions.at(id), (*corners)[k]});
    }
  }
  const int min_corners = o.min_corners > 0 ? o.min_corners : 8;
  return Finish(std::move(c), markers, min_corners, o.max_homography_rms_px, gray);
}

// ---- ChArUco ----

cv::Ptr<cv::aruco::Dictionary> DictionaryByName(const std::string& name) {
  return cv::aruco::getPredefinedDictionary(
      static_cast<cv::aruco::PREDEFINED_DICTIONARY_NAME>(ArucoDictionaryId(name)));
}

std::optional<BoardObservation> DetectCharuco(const Board& board, const cv::Mat& gray,
                                              const DetectionOptions& o) {
  cv::Ptr<cv::aruco::Dictionary> dict = DictionaryByName(board.dictionary);
  cv::Ptr<cv::aruco::CharucoBoard> cb = cv::aruco::CharucoBoard::create(
      board.cols, board.rows, static_cast<float>(board.square_size_m),
      static_cast<float>(board.marker_size_m), dict);
  cv::Ptr<cv::aruco::DetectorParameters> params = cv::aruco::DetectorParameters::create();
  std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(gray, dict, marker_corners, marker_ids, params, rejected);
  // Keep the board's markers only.
  const int n_markers = static_cast<int>(cb->ids.size());
  std::vector<std::vector<cv::Point2f>> mc;
  std::vector<int> mi;
  for (std::size_t i = 0; i < marker_ids.size(); ++i) {
    if (marker_ids[i] >= 0 && marker_ids[i] < n_markers) {
      mc.push_back(marker_corners[i]);
      mi.push_back(marker_ids[i]);
    }
  }
  if (mi.empty()) return std::nullopt;
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  if (o.camera != nullptr && o.camera->model() == kt::DistortionModel::kRadialTangential) {
    cv::Mat k(3, 3, CV_64F);
    const Eigen::Matrix3d K = o.camera->K();
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) k.at<double>(r, col) = K(r, col);
    }
    cv::Mat d(1, static_cast<int>(o.camera->distortion().size()), CV_64F);
    for (std::size_t i = 0; i < o.camera->distortion().size(); ++i) {
      d.at<double>(0, static_cast<int>(i)) = o.camera->distortion()[i];
    }
    cv::aruco::interpolateCornersCharuco(mc, mi, gray, cb, corners, ids, k, d);
  } else {
    cv::aruco::interpolateCornersCharuco(mc, mi, gray, cb, corners, ids);
  }
  const std::map<int, Eigen::Vector2d> positions = CornerPositions(board);
  std::vector<Candidate> c;
  for (std::size_t i = 0; i < ids.size() && i < corners.size(); ++i) {
    const auto it = positions.find(ids[i]);
    if (it == positions.end()) continue;
    c.push_back(
        {ids[i], it->second,
         Eigen::Vector2d(corners[i].x - kCharucoOffsetPx, corners[i].y - kCharucoOffsetPx)});
  }
  const int min_corners = o.min_corners > 0 ? o.min_corners : 6;
  return Finish(std::move(c), static_cast<int>(mi.size()), min_corners, o.max_homography_rms_px,
                gray);
}

// ---- Chessboard ----

// Mean intensity in a small disc around p (or −1 outside the image).
double MeanAround(const cv::Mat& gray, const Eigen::Vector2d& p, double radius) {
  const int r = std::max(1, static_cast<int>(radius));
  const int cx = static_cast<int>(std::lround(p.x())), cy = static_cast<int>(std::lround(p.y()));
  double sum = 0.0;
  int n = 0;
  for (int y = cy - r; y <= cy + r; ++y) {
    for (int x = cx - r; x <= cx + r; ++x) {
      if (x < 0 || y < 0 || x >= gray.cols || y >= gray.rows) continue;
      if ((x - cx) * (x - cx) + (y - cy) * (y - cy) > r * r) continue;
      sum += gray.at<std::uint8_t>(y, x);
      ++n;
    }
  }
  return n > 0 ? sum / n : -1.0;
}

std::optional<BoardObservation> DetectChessboard(const Board& board, const cv::Mat& gray,
                                                 const DetectionOptions& o) {
  const int w = board.cols - 1, h = board.rows - 1;
  std::vector<cv::Point2f> pts;
  auto classic = [&] {
    pts.clear();
    return cv::findChessboardCorners(
        gray, cv::Size(w, h), pts,
        cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
  };
  auto sector_based = [&] {
    pts.clear();
    return cv::findChessboardCornersSB(gray, cv::Size(w, h), pts, cv::CALIB_CB_NORMALIZE_IMAGE);
  };
  const bool found =
      o.chessboard_sector_based ? (sector_based() || classic()) : (classic() || sector_based());
  if (!found || static_cast<int>(pts.size()) != w * h) return std::nullopt;
  // Grid as [r][c] in OpenCV's order.
  auto at = [&](const std::vector<Eigen::Vector2d>& g, int r, int c) { return g[r * w + c]; };
  std::vector<Eigen::Vector2d> grid(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) grid[i] = Eigen::Vector2d(pts[i].x, pts[i].y);
  // Handedness: the board seen from the front has image cross(x axis, y axis) > 0 (y down).
  {
    const Eigen::Vector2d ex = at(grid, 0, w - 1) - at(grid, 0, 0);
    const Eigen::Vector2d ey = at(grid, h - 1, 0) - at(grid, 0, 0);
    if (ex.x() * ey.y() - ex.y() * ey.x() < 0.0) {
      std::vector<Eigen::Vector2d> m(grid.size());
      for (int r = 0; r < h; ++r) {
        for (int c = 0; c < w; ++c) m[r * w + c] = at(grid, r, w - 1 - c);
      }
      grid.swap(m);
    }
  }
  // Candidate orderings: rotations keeping the (w, h) shape.
  std::vector<std::vector<Eigen::Vector2d>> cands;
  cands.push_back(grid);
  {
    std::vector<Eigen::Vector2d> r180(grid.rbegin(), grid.rend());
    cands.push_back(std::move(r180));
  }
  if (w == h) {
    std::vector<Eigen::Vector2d> r90(grid.size()), r270(grid.size());
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        r90[r * w + c] = at(grid, w - 1 - c, r);
        r270[r * w + c] = at(grid, c, h - 1 - r);
      }
    }
    cands.push_back(std::move(r90));
    cands.push_back(std::move(r270));
  }
  // Colour of square (0, 0) (black by convention) versus square (0, 1), sampled at their centres.
  int best = 0;
  double best_score = -1e300;
  for (std::size_t i = 0; i < cands.size(); ++i) {
    const auto& g = cands[i];
    const Eigen::Vector2d ex = at(g, 0, 1) - at(g, 0, 0);
    const Eigen::Vector2d ey = at(g, 1, 0) - at(g, 0, 0);
    const Eigen::Vector2d c00 = at(g, 0, 0) - 0.5 * ex - 0.5 * ey;
    const Eigen::Vector2d c01 = at(g, 0, 0) + 0.5 * ex - 0.5 * ey;
    const double radius = 0.2 * std::min(ex.norm(), ey.norm());
    const double i00 = MeanAround(gray, c00, radius), i01 = MeanAround(gray, c01, radius);
    const bool colour_ok = i00 >= 0.0 && i01 >= 0.0 && i00 < i01;
    const Eigen::Vector2d xdir = at(g, 0, w - 1) - at(g, 0, 0);
    const double cosine = xdir.x() / std::max(xdir.norm(), 1e-12);
    const double score = (colour_ok ? 10.0 : 0.0) + cosine;
    if (score > best_score) {
      best_score = score;
      best = static_cast<int>(i);
    }
  }
  // A colour-blind board (rows + cols even) gives every 180° candidate the same colour verdict,
  // so the cosine decides; with rows + cols odd the colour decides.
  const auto& g = cands[best];
  std::vector<cv::Point2f> out(g.size());
  for (std::size_t i = 0; i < g.size(); ++i) {
    out[i] = cv::Point2f(static_cast<float>(g[i].x()), static_cast<float>(g[i].y()));
  }
  if (o.refine_corners) {
    // Window inside one square.
    double min_edge = 1e300;
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c + 1 < w; ++c)
        min_edge = std::min(min_edge, (at(g, r, c + 1) - at(g, r, c)).norm());
    }
    for (int r = 0; r + 1 < h; ++r) {
      for (int c = 0; c < w; ++c)
        min_edge = std::min(min_edge, (at(g, r + 1, c) - at(g, r, c)).norm());
    }
    const int hw = HalfWindow(o, min_edge, 0.45 * min_edge);
    RefineCorners(gray, &out, hw);
  }
  const std::map<int, Eigen::Vector2d> positions = CornerPositions(board);
  std::vector<Candidate> c;
  for (int i = 0; i < w * h; ++i)
    c.push_back({i, positions.at(i), Eigen::Vector2d(out[i].x, out[i].y)});
  const int min_corners = o.min_corners > 0 ? o.min_corners : w * h;
  return Finish(std::move(c), 0, min_corners, o.max_homography_rms_px, gray);
}

}  // namespace

double FitHomographyRms(const std::vector<Eigen::Vector2d>& plane,
                        const std::vector<Eigen::Vector2d>& pixels,
                        std::vector<double>* residuals) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (residuals != nullptr) residuals->assign(pixels.size(), nan);
  if (plane.size() != pixels.size() || plane.size() < 4) return nan;
  std::vector<cv::Point2d> src(plane.size()), dst(plane.size());
  for (std::size_t i = 0; i < plane.size(); ++i) {
    src[i] = cv::Point2d(plane[i].x(), plane[i].y());
    dst[i] = cv::Point2d(pixels[i].x(), pixels[i].y());
  }
  cv::Mat H;
  try {
    H = cv::findHomography(src, dst, 0);
  } catch (const cv::Exception&) {
    return nan;
  }
  if (H.empty()) return nan;
  double sum = 0.0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    const double x = src[i].x, y = src[i].y;
    const double w = H.at<double>(2, 0) * x + H.at<double>(2, 1) * y + H.at<double>(2, 2);
    const double u = (H.at<double>(0, 0) * x + H.at<double>(0, 1) * y + H.at<double>(0, 2)) / w;
    const double v = (H.at<double>(1, 0) * x + H.at<double>(1, 1) * y + H.at<double>(1, 2)) / w;
    const double r2 = (u - dst[i].x) * (u - dst[i].x) + (v - dst[i].y) * (v - dst[i].y);
    if (residuals != nullptr) (*residuals)[i] = std::sqrt(r2);
    sum += r2;
  }
  return std::sqrt(sum / static_cast<double>(src.size()));
}

std::optional<BoardObservation> DetectBoard(const Board& board, const std::uint8_t* gray, int width,
                                            int height, int stride,
                                            const DetectionOptions& options) {
  board.Validate();
  if (!(options.apriltag.quad_decimate >= 1.0) || !std::isfinite(options.apriltag.quad_decimate)) {
    throw Error::Usage("DetectionOptions: apriltag.quad_decimate must be ≥ 1");
  }
  if (options.apriltag.threads < 1) {
    throw Error::Usage("DetectionOptions: apriltag.threads must be ≥ 1");
  }
  if (options.refine_half_window_px < 0) {
    throw Error::Usage("DetectionOptions: refine_half_window_px must be ≥ 0");
  }
  if (options.apriltag.min_white_black_diff < 0 || options.apriltag.min_white_black_diff > 255) {
    throw Error::Usage("DetectionOptions: apriltag.min_white_black_diff must be in 0…255");
  }
  if (width <= 0 || height <= 0) return std::nullopt;
  if (gray == nullptr || stride < width) {
    throw Error::Usage("DetectBoard: null image buffer or stride < width");
  }
  // OpenCV only reads the buffer here.
  const cv::Mat given(height, width, CV_8UC1, const_cast<std::uint8_t*>(gray),
                      static_cast<std::size_t>(stride));
  cv::Mat negative;  // OpenCV's allocation: 64-byte aligned, as the callers' copies are
  if (board.inverted) cv::bitwise_not(given, negative);
  const cv::Mat& mat = board.inverted ? negative : given;
  switch (board.type) {
    case Board::Type::kAprilGrid:
      return DetectAprilGrid(board, mat, options);
    case Board::Type::kCharuco:
      return DetectCharuco(board, mat, options);
    case Board::Type::kChessboard:
      return DetectChessboard(board, mat, options);
  }
  return std::nullopt;
}

std::optional<BoardObservation> DetectBoardEnlarged(const Board& board, const std::uint8_t* gray,
                                                    int width, int height, int stride,
                                                    const DetectionOptions& options) {
  if (width <= 0 || height <= 0) return std::nullopt;
  if (gray == nullptr || stride < width) {
    throw Error::Usage("DetectBoardEnlarged: null image buffer or stride < width");
  }
  // Copied into OpenCV's 64-byte-aligned buffer first: OpenCV picks its SIMD paths by alignment.
  const cv::Mat image = cv::Mat(height, width, CV_8U, const_cast<std::uint8_t*>(gray),
                                static_cast<std::size_t>(stride))
                            .clone();
  std::optional<BoardObservation> best;
  double best_scale = 1.0;
  for (const double scale : {1.5, 2.0}) {
    cv::Mat big;  // OpenCV's allocator aligns to 64 bytes
    cv::resize(image, big, cv::Size(), scale, scale, cv::INTER_LINEAR);
    std::optional<BoardObservation> ob =
        DetectBoard(board, big.data, big.cols, big.rows, static_cast<int>(big.step), options);
    if (ob && (!best || ob->corner_ids.size() > best->corner_ids.size())) {
      best = std::move(ob);
      best_scale = scale;
    }
  }
  if (!best) return std::nullopt;
  // Pixel centres: x_big + 0.5 = scale · (x + 0.5).
  for (Eigen::Vector2d& p : best->pixels) p = (p.array() + 0.5) / best_scale - 0.5;
  return best;
}

std::optional<BoardObservation> DetectBoard(const Board& board, const vision::Frame& image,
                                            const DetectionOptions& options) {
  if (image.width <= 0 || image.height <= 0) return std::nullopt;
  if (image.pixels.size() <
      static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height)) {
    throw Error::Usage("DetectBoard: frame buffer smaller than width × height");
  }
  return DetectBoard(board, image.pixels.data(), image.width, image.height, image.width, options);
}

}  // namespace kt::calib
