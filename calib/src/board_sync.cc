#include "kinetrace/calib/board_sync.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <optional>

#include "calib_internal.h"
#include "kinetrace/calib/footage_timing.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/line_fit.h"
#include "kinetrace/core/units.h"

namespace kt::calib {
namespace {

using internal::Pose;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// One camera's board poses by own frame (std::nullopt where it saw no usable board).
using PoseTrack = std::vector<std::optional<Pose>>;

PoseTrack PosesOf(const Board& board, const Camera& cam, const std::vector<ViewObservation>& views,
                  int min_corners) {
  std::map<int, Eigen::Vector3d> points;
  for (const Board::Corner& c : board.Corners()) points.emplace(c.id, c.position);
  int last = -1;
  for (const ViewObservation& v : views) last = std::max(last, v.frame);
  PoseTrack track(static_cast<std::size_t>(last + 1));
  for (const ViewObservation& v : views) {
    if (v.frame < 0 || static_cast<int>(v.corner_ids.size()) < min_corners) continue;
    std::vector<Eigen::Vector3d> object;
    std::vector<Eigen::Vector2d> pixels;
    for (std::size_t i = 0; i < v.corner_ids.size(); ++i) {
      const auto p = points.find(v.corner_ids[i]);
      if (p == points.end()) continue;
      object.push_back(p->second);
      pixels.push_back(v.pixels[i]);
    }
    if (static_cast<int>(object.size()) < min_corners) continue;
    track[v.frame] = internal::SolveBoardPose(cam, object, pixels);
  }
  return track;
}

// The result of searching one camera's offset against one placed camera.
struct PairSearch {
  std::vector<int> offsets;
  std::vector<double> curve;
  std::vector<int> pairs;  // frames seen together per candidate
  int best = -1;           // index into offsets (−1: no candidate had enough pairs)
};

// Scores the frames paired at one candidate (B's frame k with A's k − d): the mean capped
// distance (px) in A's image of the outline under A's pose and under B's moved by the best of
// the hypotheses.
double ScorePairs(const std::vector<std::pair<const Pose*, const Pose*>>& pairs,
                  const Camera& cam_a, const std::vector<Eigen::Vector3d>& outline,
                  const BoardOffsetOptions& o) {
  const int n = static_cast<int>(pairs.size());
  // A's projections of the outline, once per pair.
  std::vector<std::array<Eigen::Vector2d, 4>> seen(n);
  std::vector<char> valid(n, 1);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 4; ++k) {
      const auto px = cam_a.ProjectCamera(pairs[i].first->R * outline[k] + pairs[i].first->t);
      if (!px) {
        valid[i] = 0;
        break;
      }
      seen[i][k] = *px;
    }
  }
  const int h = std::min(o.hypotheses, n);
  double best = std::numeric_limits<double>::infinity();
  for (int j = 0; j < h; ++j) {
    const int at = static_cast<int>((static_cast<long>(j) * n) / h);
    // X = T_A · T_B⁻¹ (camera B → camera A).
    const Pose X = *pairs[at].first * pairs[at].second->Inverse();
    // B's centre in A's frame is t_X: two cameras cannot stand in one place (a board moved the
    // same way in front of each camera in turn pairs them so at a wrong offset).
    if (X.t.norm() < o.min_baseline_m) continue;
    double sum = 0.0;
    for (int i = 0; i < n && sum < best * n; ++i) {
      if (!valid[i]) {
        sum += o.cap_px;
        continue;
      }
      const Pose moved = X * *pairs[i].second;
      double d = 0.0;
      for (int k = 0; k < 4; ++k) {
        const auto px = cam_a.ProjectCamera(moved.R * outline[k] + moved.t);
        d += px ? (*px - seen[i][k]).norm() : o.cap_px;
      }
      sum += std::min(o.cap_px, d / 4.0);
    }
    best = std::min(best, sum / n);
  }
  return best;
}

PairSearch SearchPair(const PoseTrack& a, const PoseTrack& b, const Camera& cam_a,
                      const std::vector<Eigen::Vector3d>& outline, const BoardOffsetOptions& o) {
  PairSearch s;
  const int span = static_cast<int>(std::lround(o.max_offset_s * o.fps));
  for (int d = -span; d <= span; ++d) {
    std::vector<int> frames;  // B's frames k with A's k − d
    for (int k = std::max(0, d); k < static_cast<int>(b.size()); ++k) {
      const int j = k - d;
      if (j >= static_cast<int>(a.size())) break;
      if (b[k] && a[j]) frames.push_back(k);
    }
    s.offsets.push_back(d);
    s.pairs.push_back(static_cast<int>(frames.size()));
    if (static_cast<int>(frames.size()) < o.min_pairs) {
      s.curve.push_back(kNaN);
      continue;
    }
    const int m = std::min(o.max_pairs, static_cast<int>(frames.size()));
    std::vector<std::pair<const Pose*, const Pose*>> pairs;
    for (int i = 0; i < m; ++i) {
      const int k = frames[(static_cast<long>(i) * frames.size()) / m];
      pairs.push_back({&*a[k - d], &*b[k]});
    }
    const double v = ScorePairs(pairs, cam_a, outline, o);  // ∞: no hypothesis
    s.curve.push_back(std::isfinite(v) ? v : kNaN);
    const int idx = static_cast<int>(s.curve.size()) - 1;
    if (std::isfinite(v) && (s.best < 0 || v < s.curve[s.best])) s.best = idx;
  }
  return s;
}

// Weights on frames ⌊p⌋ − 1 … ⌊p⌋ + 2 that interpolate a track at fractional frame p exactly for
// motion up to quadratic in time and with the same noise gain Σw² = 41/64 at every p: the cubic's
// (Lagrange) weights plus λ·(−1, 3, −3, 1), λ solving Σw² = 41/64 (the cubic's own gain at the
// midpoint, the largest of its least gains along that direction). Plain interpolation averages
// the noise of its frames by an amount that depends on p (by half at the midpoint): agreement
// measures, which include the noise, would then draw every sub-frame offset to the midpoint.
std::array<double, 4> EvenNoiseWeights(double u) {
  std::array<double, 4> cubic;
  internal::CubicLagrangeWeights(u, cubic.data(), nullptr);
  const std::array<double, 4> v = {-1.0, 3.0, -3.0, 1.0};
  constexpr double kGain = 41.0 / 64.0;
  double g = 0.0, cv = 0.0;
  for (int i = 0; i < 4; ++i) {
    g += cubic[i] * cubic[i];
    cv += cubic[i] * v[i];
  }
  // 20·λ² + 2·cv·λ + (g − kGain) = 0, the root nearer 0.
  const double disc = std::max(0.0, 4.0 * cv * cv - 80.0 * (g - kGain));
  const double r1 = (-2.0 * cv + std::sqrt(disc)) / 40.0, r2 = (-2.0 * cv - std::sqrt(disc)) / 40.0;
  const double lambda = std::abs(r1) < std::abs(r2) ? r1 : r2;
  std::array<double, 4> w;
  for (int i = 0; i < 4; ++i) w[i] = cubic[i] + lambda * v[i];
  return w;
}

// The pose of `track` at fractional frame p from frames ⌊p⌋ − 1 … ⌊p⌋ + 2 (EvenNoiseWeights;
// rotations combined in the tangent space at frame ⌊p⌋'s); std::nullopt where one is missing.
std::optional<Pose> PoseAt(const PoseTrack& track, double p) {
  const int k = static_cast<int>(std::floor(p));
  if (k - 1 < 0 || k + 2 >= static_cast<int>(track.size())) return std::nullopt;
  for (int i = k - 1; i <= k + 2; ++i) {
    if (!track[i]) return std::nullopt;
  }
  const std::array<double, 4> w = EvenNoiseWeights(p - k);
  const Pose& base = *track[k];
  Eigen::Vector3d omega = Eigen::Vector3d::Zero(), t = Eigen::Vector3d::Zero();
  for (int i = 0; i < 4; ++i) {
    const Pose& q = *track[k - 1 + i];
    const Eigen::AngleAxisd d(base.R.transpose() * q.R);
    omega += w[i] * d.angle() * d.axis();
    t += w[i] * q.t;
  }
  Pose out;
  out.R = omega.norm() > 0.0
              ? Eigen::Matrix3d(base.R * Eigen::AngleAxisd(omega.norm(), omega.normalized()))
              : base.R;
  out.t = t;
  return out;
}

// The agreement (ScorePairs) of A's frames `a_frames` with B's poses at fractional frames
// `b_positions` + shift, on a grid of 0.05 frame for shifts within ±1 frame; the best shift
// refined by the parabola through it and its neighbours. std::nullopt when fewer than half the
// pairs have B's poses at some shift or the best lies at the grid's ends (no minimum within a
// frame).
std::optional<double> BestShift(const PoseTrack& a, const PoseTrack& b, const Camera& cam_a,
                                const std::vector<Eigen::Vector3d>& outline,
                                const std::vector<int>& a_frames,
                                const std::vector<double>& b_positions,
                                const BoardOffsetOptions& o) {
  const int n = static_cast<int>(a_frames.size());
  const int m = std::min(o.max_pairs, n);
  constexpr int kSteps = 20;  // per frame
  std::vector<double> score;
  for (int i = -kSteps; i <= kSteps; ++i) {
    const double shift = static_cast<double>(i) / kSteps;
    std::vector<Pose> moved;
    std::vector<const Pose*> seen;
    for (int q = 0; q < m; ++q) {
      const int at = static_cast<int>((static_cast<long>(q) * n) / m);
      const std::optional<Pose> pose = PoseAt(b, b_positions[at] + shift);
      if (!pose || !a[a_frames[at]]) continue;
      moved.push_back(*pose);
      seen.push_back(&*a[a_frames[at]]);
    }
    std::vector<std::pair<const Pose*, const Pose*>> pairs;
    for (std::size_t q = 0; q < moved.size(); ++q) pairs.push_back({seen[q], &moved[q]});
    const double v =
        2 * static_cast<int>(pairs.size()) < m ? kNaN : ScorePairs(pairs, cam_a, outline, o);
    score.push_back(std::isfinite(v) ? v : kNaN);
  }
  int best = -1;
  for (int i = 0; i < static_cast<int>(score.size()); ++i) {
    if (std::isfinite(score[i]) && (best < 0 || score[i] < score[best])) best = i;
  }
  if (best <= 0 || best + 1 >= static_cast<int>(score.size()) || !std::isfinite(score[best - 1]) ||
      !std::isfinite(score[best + 1])) {
    return std::nullopt;
  }
  double step = static_cast<double>(best - kSteps);
  const double l = score[best - 1], c = score[best], r = score[best + 1];
  const double den = l - 2.0 * c + r;
  if (den > 0.0) step += 0.5 * (l - r) / den;
  return step / kSteps;
}

// The sub-frame rest u (frames, within ±1) of camera B against A at integer offset d: B's
// position k + u pairs with A's frame k − d (BestShift about B's whole frames). std::nullopt with
// fewer than min_pairs frames seen together, or without a minimum within a frame.
std::optional<double> SubFrameRest(const PoseTrack& a, const PoseTrack& b, const Camera& cam_a,
                                   const std::vector<Eigen::Vector3d>& outline, int d,
                                   const BoardOffsetOptions& o) {
  std::vector<int> a_frames;
  std::vector<double> b_positions;
  for (int k = std::max(0, d); k < static_cast<int>(b.size()); ++k) {
    const int j = k - d;
    if (j >= static_cast<int>(a.size())) break;
    if (a[j] && b[k]) {
      a_frames.push_back(j);
      b_positions.push_back(k);
    }
  }
  if (static_cast<int>(a_frames.size()) < o.min_pairs) return std::nullopt;
  return BestShift(a, b, cam_a, outline, a_frames, b_positions, o);
}

// One window's timing: its pairs' mean reference time and the time offset (s) at which they
// agree best.
struct TimingWindow {
  double centre_s = 0.0;
  double offset_s = 0.0;
};

// Refines camera B's timing (`b_out`, placed against camera a of final timing `a_timing`): see
// the file comment.
void RefineTiming(const PoseTrack& a, const PoseTrack& b, const Camera& cam_a,
                  const std::vector<Eigen::Vector3d>& outline, const BoardOffset& a_timing,
                  const BoardOffsetOptions& o, BoardOffset* b_out) {
  const FootageTiming ta{a_timing.frame_offset, a_timing.time_offset_s, a_timing.rate_ratio};
  const FootageTiming tb{b_out->frame_offset, b_out->time_offset_s, 1.0};
  // A's frames with poses, their reference times and B's positions there at the timing so far
  // (rate 1), where B has a pose.
  std::vector<double> times, positions;
  std::vector<int> frames;
  for (int j = 0; j < static_cast<int>(a.size()); ++j) {
    if (!a[j]) continue;
    const double t = ta.ReferenceFrameOf(j, o.fps) / o.fps;
    const double p = tb.FrameAt(t * o.fps, o.fps);
    const int k = static_cast<int>(std::lround(p));
    if (k < 0 || k >= static_cast<int>(b.size()) || !b[k]) continue;
    times.push_back(t);
    positions.push_back(p);
    frames.push_back(j);
  }
  std::vector<TimingWindow> windows;
  std::size_t begin = 0;
  while (begin < times.size()) {
    std::size_t end = begin;
    while (end < times.size() && times[end] < times[begin] + o.window_s) ++end;
    if (2 * static_cast<int>(end - begin) >= o.min_pairs) {
      const std::vector<int> wa(frames.begin() + begin, frames.begin() + end);
      const std::vector<double> wp(positions.begin() + begin, positions.begin() + end);
      if (const std::optional<double> shift = BestShift(a, b, cam_a, outline, wa, wp, o)) {
        // B's position p + shift is exposed at A's time t: the local offset (rate 1) moves by
        // −shift / fps.
        TimingWindow w;
        const double n = static_cast<double>(end - begin);
        for (std::size_t q = begin; q < end; ++q) w.centre_s += times[q] / n;
        w.offset_s = b_out->time_offset_s - *shift / o.fps;
        windows.push_back(w);
      }
    }
    begin = end;
  }
  b_out->windows = static_cast<int>(windows.size());
  if (windows.empty()) {
    b_out->time_offset_se_s = kNaN;
    return;
  }
  const double span = windows.back().centre_s - windows.front().centre_s;
  const bool slope = o.estimate_rate && windows.size() >= 3 && span >= o.min_rate_span_s;
  const double off_s = b_out->frame_offset / o.fps;
  // The local offset δ(t) = (1 − r)(t + off/fps) + r·τ: at t = −off/fps it is r·τ.
  std::vector<double> centres, offsets;
  for (const TimingWindow& w : windows) {
    centres.push_back(w.centre_s);
    offsets.push_back(w.offset_s);
  }
  RobustLine line = FitRobustLine(centres, offsets, slope, 1e-7);
  if (line.slope && !(std::abs(line.b) >= 3.0 * line.se_b)) {
    line = FitRobustLine(centres, offsets, false, 1e-7);
  }
  const double r = 1.0 - line.b;
  double tau = (line.a - line.b * off_s) / r;
  const int whole = static_cast<int>(std::lround(tau * o.fps));
  b_out->frame_offset -= whole;  // t(k) = (k / r − (off − whole)) / fps + (τ − whole / fps)
  tau -= whole / o.fps;
  b_out->time_offset_s = tau;
  b_out->rate_ratio = r;
  b_out->rate_fitted = line.slope;
  b_out->time_offset_se_s = line.SeAt(-off_s) / r;
  b_out->rate_se_ppm = line.slope ? 1e6 * line.se_b : 0.0;
}

// Status, rivals and message of a search of camera `name` against `other`.
void Judge(const PairSearch& s, const std::string& name, const std::string& other,
           const BoardOffsetOptions& o, BoardOffset* out) {
  out->candidate_offsets = s.offsets;
  out->curve_px = s.curve;
  out->rivals.clear();
  if (s.best < 0) {
    out->status = BoardOffsetStatus::kNoOverlap;
    out->message = name + " sees the board together with " + other + " in fewer than " +
                   std::to_string(o.min_pairs) + " frames at every offset within ±" +
                   FormatNumber(o.max_offset_s) + " s";
    return;
  }
  std::vector<double> finite;
  for (double v : s.curve) {
    if (std::isfinite(v)) finite.push_back(v);
  }
  std::nth_element(finite.begin(), finite.begin() + finite.size() / 2, finite.end());
  const double median = finite[finite.size() / 2];
  const double best = s.curve[s.best];
  out->frame_offset = s.offsets[s.best];
  out->pairs = s.pairs[s.best];
  out->agreement_px = best;
  const double depth = median - best;
  if (finite.size() < 5 || depth < o.min_depth_fraction * median) {
    out->status = BoardOffsetStatus::kInsufficient;
    out->message = "no offset against " + other +
                   " agrees distinctly better than the others (best " + FormatNumber(best) +
                   " px at " + std::to_string(out->frame_offset) + " frames, median " +
                   FormatNumber(median) +
                   " px): the board moves too little, or too few frames "
                   "are seen together";
    return;
  }
  std::vector<std::pair<double, int>> minima;
  const int n = static_cast<int>(s.curve.size());
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(s.curve[i]) || std::abs(i - s.best) <= 2) continue;
    const double left = i > 0 && std::isfinite(s.curve[i - 1]) ? s.curve[i - 1] : kNaN;
    const double right = i + 1 < n && std::isfinite(s.curve[i + 1]) ? s.curve[i + 1] : kNaN;
    if ((std::isfinite(left) && left < s.curve[i]) || (std::isfinite(right) && right < s.curve[i]))
      continue;
    if (s.curve[i] - best < o.ambiguity_fraction * depth) minima.push_back({s.curve[i], i});
  }
  if (!minima.empty()) {
    std::sort(minima.begin(), minima.end());
    out->status = BoardOffsetStatus::kAmbiguous;
    out->rivals.push_back(out->frame_offset);
    std::string list = std::to_string(out->frame_offset);
    for (const auto& [v, i] : minima) {
      out->rivals.push_back(s.offsets[i]);
      list += ", " + std::to_string(s.offsets[i]);
    }
    out->message = "several offsets against " + other + " agree about equally well (frames " +
                   list + "): the board's motion repeats; wave it irregularly";
    return;
  }
  out->status = BoardOffsetStatus::kFound;
  out->message = std::to_string(out->frame_offset) + " frames against " + other + " (" +
                 std::to_string(out->pairs) + " frames seen together, " + FormatNumber(best) +
                 " px against a median of " + FormatNumber(median) + " px)";
}

}  // namespace

std::string_view ToString(BoardOffsetStatus status) {
  switch (status) {
    case BoardOffsetStatus::kReference:
      return "reference";
    case BoardOffsetStatus::kFound:
      return "found";
    case BoardOffsetStatus::kAmbiguous:
      return "ambiguous";
    case BoardOffsetStatus::kNoOverlap:
      return "no_overlap";
    case BoardOffsetStatus::kInsufficient:
      return "insufficient";
  }
  return "unknown";
}

std::vector<BoardOffset> EstimateBoardOffsets(
    const Board& board, const std::vector<Camera>& cameras,
    const std::vector<std::vector<ViewObservation>>& views, const BoardOffsetOptions& o) {
  const int n = static_cast<int>(cameras.size());
  if (static_cast<int>(views.size()) != n) {
    throw Error::Usage("board sync: " + std::to_string(views.size()) + " view lists for " +
                       std::to_string(n) + " cameras");
  }
  if (!(o.fps > 0.0) || !(o.max_offset_s > 0.0) || !(o.cap_px > 0.0)) {
    throw Error::Usage("board sync: fps, max_offset_s and cap_px must be positive");
  }
  if (o.reference < 0 || o.reference >= n) {
    throw Error::Usage("board sync: reference camera " + std::to_string(o.reference) +
                       " out of range");
  }
  const double w = board.Width(), h = board.Height();
  const std::vector<Eigen::Vector3d> outline = {{0, 0, 0}, {w, 0, 0}, {w, h, 0}, {0, h, 0}};
  std::vector<PoseTrack> tracks;
  for (int c = 0; c < n; ++c) tracks.push_back(PosesOf(board, cameras[c], views[c], o.min_corners));

  std::vector<BoardOffset> out(n);
  for (int c = 0; c < n; ++c) out[c].name = cameras[c].name();
  std::vector<bool> placed(n, false);
  placed[o.reference] = true;
  out[o.reference].status = BoardOffsetStatus::kReference;
  out[o.reference].message = "the reference camera";
  // Searches of camera b against camera a, computed once.
  std::map<std::pair<int, int>, PairSearch> searches;
  auto search = [&](int b, int a) -> const PairSearch& {
    auto it = searches.find({b, a});
    if (it == searches.end()) {
      it = searches
               .emplace(std::make_pair(b, a),
                        SearchPair(tracks[a], tracks[b], cameras[a], outline, o))
               .first;
    }
    return it->second;
  };
  while (true) {
    // The unplaced cameras' clear offsets against placed cameras, most frames seen together
    // first; the first whose sub-frame rest the poses pin down is placed.
    struct Candidate {
      int pairs, b, a;
      BoardOffset result;
    };
    std::vector<Candidate> candidates;
    for (int b = 0; b < n; ++b) {
      if (placed[b]) continue;
      for (int a = 0; a < n; ++a) {
        if (!placed[a]) continue;
        BoardOffset r = out[b];
        Judge(search(b, a), out[b].name, out[a].name, o, &r);
        if (r.status != BoardOffsetStatus::kFound) {
          // Keep the most informative failure against the reference first.
          if (a == o.reference || out[b].message.empty()) out[b] = r;
          continue;
        }
        candidates.push_back({r.pairs, b, a, std::move(r)});
      }
    }
    std::stable_sort(candidates.begin(), candidates.end(),
                     [](const Candidate& x, const Candidate& y) { return x.pairs > y.pairs; });
    bool any = false;
    for (Candidate& cand : candidates) {
      if (o.integer_only) {
        BoardOffset r = cand.result;
        r.placed_against = cand.a;
        r.frame_offset += out[cand.a].frame_offset;
        out[cand.b] = std::move(r);
        placed[cand.b] = true;
        any = true;
        break;
      }
      const std::optional<double> u = SubFrameRest(tracks[cand.a], tracks[cand.b], cameras[cand.a],
                                                   outline, cand.result.frame_offset, o);
      if (!u) {
        BoardOffset& r = out[cand.b];
        r = cand.result;
        r.status = BoardOffsetStatus::kInsufficient;
        r.message = "at its best offset against " + out[cand.a].name + " (" +
                    std::to_string(r.frame_offset) +
                    " frames) too few consecutive frames are "
                    "seen together to time it within the frame (" +
                    std::to_string(r.pairs) + " frames seen together)";
        continue;
      }
      BoardOffset r = cand.result;
      r.placed_against = cand.a;
      // B's position p_B = p_A + d + u at any reference frame: its frame offset adds d, its
      // time offset takes u (frames) off, kept within half a frame by the integer part.
      double rest = out[cand.a].time_offset_s * o.fps - *u;  // frames
      const int whole = static_cast<int>(std::lround(rest));
      rest -= whole;
      r.frame_offset += out[cand.a].frame_offset - whole;
      r.time_offset_s = rest / o.fps;
      RefineTiming(tracks[cand.a], tracks[cand.b], cameras[cand.a], outline, out[cand.a], o, &r);
      r.message += "; frame_offset " + std::to_string(r.frame_offset) + ", time_offset " +
                   FormatNumber(1e3 * r.time_offset_s) + " ms, rate_ratio " +
                   FormatNumber(r.rate_ratio) + " (" + std::to_string(r.windows) + " window(s))";
      out[cand.b] = std::move(r);
      placed[cand.b] = true;
      any = true;
      break;
    }
    if (!any) break;
  }
  return out;
}

}  // namespace kt::calib
