#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kinetrace/core/line_fit.h"
#include "sync_internal.h"

namespace kt::reconstruct::internal {
namespace {

// Scores camera `c`'s frames against the synchronised cameras with the other cameras' points
// interpolated to each point's instant.
class Scorer {
 public:
  Scorer(const std::vector<SyncCamera>& cams, int c, const std::vector<int>& synced, const Rig& rig,
         const SyncOptions& o, bool multi_view_only)
      : cam_(cams[c]),
        agreement_(cams, c, synced, rig, o.fps, o.tag_size_m, o.cap_px),
        cap_(o.cap_px),
        inlier_(o.inlier_px),
        scale_(o.cap_px / 3.0),
        min_views_(multi_view_only ? 2 : 1) {}

  struct Sum {
    double robust = 0.0;  // Σ Geman–McClure ρ
    double capped = 0.0;  // Σ min(distance, cap) (px)
    long n = 0;
    long inliers = 0;  // distances ≤ inlier_px
    double Mean() const {
      return n > 0 ? robust / static_cast<double>(n) : std::numeric_limits<double>::infinity();
    }
  };

  // Frame j's points at its own instant t_own against at t_prev (s, before each point's row
  // offset): per point seen at both, the capped squared distance at t_own minus that at t_prev;
  // their mean and its standard error, the number of points and of those closer at t_prev.
  void Compare(int j, double t_own, double t_prev, double* mean, double* se, long* n,
               long* better) const {
    double sum = 0.0, sum2 = 0.0;
    long k = 0, b_count = 0;
    for (const SyncPt& p : cam_.frames[j]) {
      int va = 0, vb = 0;
      const double a = agreement_.Distance(p, t_own + p.row_s, true, &va, j);
      const double b = agreement_.Distance(p, t_prev + p.row_s, true, &vb, j);
      if (va < min_views_ || vb < min_views_) continue;
      const double ca = std::min(a, cap_), cb = std::min(b, cap_);
      const double diff = ca * ca - cb * cb;
      sum += diff;
      sum2 += diff * diff;
      b_count += diff > 0.0;
      ++k;
    }
    *n = k;
    *better = b_count;
    *mean = k > 0 ? sum / static_cast<double>(k) : 0.0;
    const double var = k > 1 ? (sum2 - k * *mean * *mean) / static_cast<double>(k - 1) : 0.0;
    *se = k > 1 ? std::sqrt(std::max(var, 0.0) / static_cast<double>(k)) : 0.0;
  }

  // Frame j's points taken at reference time `t` (s, before each point's row offset).
  void AddFrame(int j, double t, Sum* sum) const {
    for (const SyncPt& p : cam_.frames[j]) {
      int views = 0;
      const double d = agreement_.Distance(p, t + p.row_s, true, &views, j);
      if (views < min_views_) continue;
      const double r2 = d * d;
      sum->robust += r2 / (r2 + scale_ * scale_);
      sum->capped += std::min(d, cap_);
      sum->inliers += d <= inlier_;
      ++sum->n;
    }
  }

 private:
  const SyncCamera& cam_;
  AgreementScorer agreement_;
  double cap_, inlier_, scale_;
  int min_views_;
};

struct Window {
  std::vector<int> frames;
  double centre_s = 0.0;  // mean nominal time j / fps of its frames
  double delta_s = 0.0;   // the offset minimising its score
  long points = 0;
};

// The offset δ (s) minimising window `w`'s score, frame j at (j − d)/fps + δ, searched over
// ±3 frames around `guess_s` (grid of 0.1 frame, then golden section).
void FitWindow(const Scorer& scorer, int d, double fps, double guess_s, Window* w) {
  auto score = [&](double delta, long* n) {
    Scorer::Sum sum;
    for (const int j : w->frames) scorer.AddFrame(j, (j - d) / fps + delta, &sum);
    if (n) *n = sum.n;
    return sum.Mean();
  };
  const double step = 0.25 / fps;
  double best = guess_s, best_v = std::numeric_limits<double>::infinity();
  for (int k = -12; k <= 12; ++k) {
    const double delta = guess_s + k * step;
    const double v = score(delta, nullptr);
    if (v < best_v) {
      best_v = v;
      best = delta;
    }
  }
  double lo = best - step, hi = best + step;
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double f1 = score(x1, nullptr), f2 = score(x2, nullptr);
  for (int it = 0; it < 22; ++it) {
    if (f1 < f2) {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - g * (hi - lo);
      f1 = score(x1, nullptr);
    } else {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + g * (hi - lo);
      f2 = score(x2, nullptr);
    }
  }
  w->delta_s = 0.5 * (lo + hi);
  score(w->delta_s, &w->points);
}

// The camera's frames that carry points and overlap a synchronised camera at frame offset d.
std::vector<int> OverlapFrames(const std::vector<SyncCamera>& cams, int c,
                               const std::vector<int>& synced, int d, double fps) {
  std::vector<int> out;
  const SyncCamera& cam = cams[c];
  for (std::size_t j = 0; j < cam.frames.size(); ++j) {
    if (cam.frames[j].empty() || cam.repeated[j]) continue;
    const double t = (static_cast<double>(j) - d) / fps;
    for (const int s : synced) {
      const double phi = cams[s].timing.Frame(t, fps);
      if (phi >= 1.0 && phi <= static_cast<double>(cams[s].frames.size()) - 2.0) {
        out.push_back(static_cast<int>(j));
        break;
      }
    }
  }
  return out;
}

struct LineFit {
  double a = 0.0, b = 0.0;  // δ(t) = a + b·t
  double se_a = 0.0, se_b = 0.0;
  bool slope = false;
  int used = 0;
};

// Least squares of δ on t (with slope when `slope`), windows beyond 3 robust sigmas of the first
// fit left out of the second (FitRobustLine); se_a is the standard error at t = 0.
LineFit FitLine(const std::vector<Window>& ws, bool slope) {
  std::vector<double> t, delta;
  for (const Window& w : ws) {
    t.push_back(w.centre_s);
    delta.push_back(w.delta_s);
  }
  const RobustLine line = FitRobustLine(t, delta, slope, 1e-7);
  return {line.a, line.b, line.SeAt(0.0), line.se_b, line.slope, line.used};
}

// Whether camera frame j repeats frame j − 1, from the camera's own points alone: each point
// seen in frames j − 2 … j + 2 is predicted at j by cubic interpolation through the four
// neighbours (Lagrange weights −1/6, 2/3, 2/3, −1/6); a repeated frame lies at its previous
// frame's position instead. Repeated when, of at least 6 such points, more lie nearer the
// previous frame's position than a fair coin gives (3 standard deviations), and the median
// distance to it is at most half the median distance to the prediction.
bool RepeatsItsPreviousFrame(const SyncCamera& cam, int j) {
  const int n = static_cast<int>(cam.frames.size());
  if (j < 2 || j + 2 >= n) return false;
  for (const int k : {j - 2, j - 1, j + 1, j + 2}) {
    if (cam.repeated[k]) return false;
  }
  std::vector<double> to_prediction, to_previous;
  long nearer = 0;
  for (const SyncPt& p : cam.frames[j]) {
    const SyncPt* a = cam.At(j - 2, p.kid);
    const SyncPt* b = cam.At(j - 1, p.kid);
    const SyncPt* c = cam.At(j + 1, p.kid);
    const SyncPt* e = cam.At(j + 2, p.kid);
    if (!a || !b || !c || !e) continue;
    const Eigen::Vector2d predicted = (-a->x + 4.0 * b->x + 4.0 * c->x - e->x) / 6.0;
    const double dp = (p.x - predicted).norm(), dq = (p.x - b->x).norm();
    to_prediction.push_back(dp);
    to_previous.push_back(dq);
    nearer += dq < dp;
  }
  const long m = static_cast<long>(to_prediction.size());
  if (m < 6) return false;
  const double z = (nearer - 0.5 * m) / std::sqrt(0.25 * m);
  if (!(z > 3.0)) return false;
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  return median(to_previous) <= 0.5 * median(to_prediction);
}

// The total score of `frames` with frame j at (j − d)/fps + a + b·(j/fps − tm).
double TotalScore(const Scorer& scorer, const std::vector<int>& frames, int d, double fps,
                  double tm, double a, double b) {
  Scorer::Sum sum;
  for (const int j : frames) scorer.AddFrame(j, (j - d) / fps + a + b * (j / fps - tm), &sum);
  return sum.Mean();
}

// Refines the line δ(t) = a + b·t of `fit` on the whole of `frames` (Nelder–Mead on the offset
// at the frames' mean time and the slope; the offset alone by golden section without a slope).
void RefineLine(const Scorer& scorer, const std::vector<int>& frames, int d, double fps,
                LineFit* fit) {
  if (frames.empty()) return;
  double tm = 0.0;
  for (const int j : frames) tm += j / fps;
  tm /= static_cast<double>(frames.size());
  double a = fit->a + fit->b * tm, b = fit->b;
  auto f = [&](double x, double y) { return TotalScore(scorer, frames, d, fps, tm, x, y); };
  if (!fit->slope) {
    double lo = a - 0.1 / fps, hi = a + 0.1 / fps;
    const double g = 0.5 * (std::sqrt(5.0) - 1.0);
    double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
    double f1 = f(x1, 0.0), f2 = f(x2, 0.0);
    for (int it = 0; it < 30; ++it) {
      if (f1 < f2) {
        hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = f(x1, 0.0);
      } else {
        lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = f(x2, 0.0);
      }
    }
    fit->a = 0.5 * (lo + hi);
    return;
  }
  // Nelder–Mead in (a / step_a, b / step_b).
  const double step_a = 0.05 / fps, step_b = 2e-5;
  std::array<Eigen::Vector2d, 3> x = {Eigen::Vector2d(a, b), Eigen::Vector2d(a + step_a, b),
                                      Eigen::Vector2d(a, b + step_b)};
  std::array<double, 3> v;
  for (int i = 0; i < 3; ++i) v[i] = f(x[i].x(), x[i].y());
  for (int it = 0; it < 400; ++it) {
    std::array<int, 3> order = {0, 1, 2};
    std::sort(order.begin(), order.end(), [&](int p, int q) { return v[p] < v[q]; });
    const int lo = order[0], mid = order[1], hi = order[2];
    const Eigen::Vector2d scale(step_a, step_b);
    if (((x[hi] - x[lo]).cwiseQuotient(scale)).cwiseAbs().maxCoeff() < 1e-4) break;
    const Eigen::Vector2d centre = 0.5 * (x[lo] + x[mid]);
    const Eigen::Vector2d r = centre + (centre - x[hi]);
    const double vr = f(r.x(), r.y());
    if (vr < v[lo]) {
      const Eigen::Vector2d e = centre + 2.0 * (centre - x[hi]);
      const double ve = f(e.x(), e.y());
      if (ve < vr) {
        x[hi] = e, v[hi] = ve;
      } else {
        x[hi] = r, v[hi] = vr;
      }
    } else if (vr < v[mid]) {
      x[hi] = r, v[hi] = vr;
    } else {
      const Eigen::Vector2d k = centre + 0.5 * (x[hi] - centre);
      const double vk = f(k.x(), k.y());
      if (vk < v[hi]) {
        x[hi] = k, v[hi] = vk;
      } else {
        for (const int i : {mid, hi}) {
          x[i] = x[lo] + 0.5 * (x[i] - x[lo]);
          v[i] = f(x[i].x(), x[i].y());
        }
      }
    }
  }
  const int best = static_cast<int>(std::min_element(v.begin(), v.end()) - v.begin());
  fit->b = x[best].y();
  fit->a = x[best].x() - fit->b * tm;
}

// Splits the frames into windows of about window_s (at least 3 when each keeps 10 frames).
std::vector<Window> MakeWindows(const std::vector<int>& frames, double window_s, double fps) {
  std::vector<Window> ws;
  if (frames.empty()) return ws;
  const double span = (frames.back() - frames.front() + 1) / fps;
  int n = static_cast<int>(std::floor(span / window_s));
  n = std::max(n, std::min(3, static_cast<int>(frames.size()) / 10));
  n = std::max(n, 1);
  ws.resize(n);
  const double first = frames.front();
  const double width = (frames.back() - frames.front() + 1.0) / n;
  for (const int j : frames) {
    const int w = std::min(n - 1, static_cast<int>((j - first) / width));
    ws[w].frames.push_back(j);
  }
  ws.erase(
      std::remove_if(ws.begin(), ws.end(), [](const Window& w) { return w.frames.size() < 3; }),
      ws.end());
  for (Window& w : ws) {
    double s = 0.0;
    for (const int j : w.frames) s += j / fps;
    w.centre_s = s / static_cast<double>(w.frames.size());
  }
  return ws;
}

}  // namespace

void RefineTiming(std::vector<SyncCamera>& cams, int c, const std::vector<int>& synced,
                  const Rig& rig, const SyncOptions& o, bool multi_view_only, bool again,
                  CameraSync* out) {
  const double fps = o.fps;
  const int d = out->frame_offset;
  const int windows_before = out->windows;
  const Scorer scorer(cams, c, synced, rig, o, multi_view_only);
  const Scorer any_view(cams, c, synced, rig, o, false);  // repeated frames: every shared point
  SyncCamera& cam = cams[c];
  LineFit fit;
  int windows = 0;
  for (int pass = 0; pass < 2; ++pass) {
    const std::vector<int> frames = OverlapFrames(cams, c, synced, d, fps);
    if (again) {
      // From the current timing: frame j at (j − d)/fps + a + b·j/fps.
      fit.a = (d - out->frame_offset) / fps + out->time_offset_s;
      fit.b = 1.0 / out->rate_ratio - 1.0;
      fit.slope = out->rate_fitted;
      fit.se_a = out->time_offset_se_s;
      fit.se_b = 1e-6 * out->rate_se_ppm;
      windows = windows_before;
      if (frames.empty()) break;
    } else {
      std::vector<Window> ws = MakeWindows(frames, o.window_s, fps);
      double guess = 0.0;
      for (Window& w : ws) {
        FitWindow(scorer, d, fps, guess, &w);
        if (w.points >= 30) guess = w.delta_s;  // drift: the next window starts from this one
      }
      ws.erase(std::remove_if(ws.begin(), ws.end(), [](const Window& w) { return w.points < 30; }),
               ws.end());
      windows = static_cast<int>(ws.size());
      if (ws.empty()) break;
      const double span = ws.back().centre_s - ws.front().centre_s;
      fit = FitLine(ws, o.estimate_rate && ws.size() >= 3 && span >= o.min_rate_span_s);
      // A rate that the windows do not tell from 1 is not fitted.
      if (fit.slope && !(std::abs(fit.b) >= 3.0 * fit.se_b)) fit = FitLine(ws, false);
    }
    RefineLine(scorer, frames, d, fps, &fit);
    if (pass == 1 || !o.find_repeated_frames) break;
    // Repeated frames: its own points lie at the previous frame's positions
    // (RepeatsItsPreviousFrame), or its points agree clearly better with the other cameras at the
    // previous frame's instant than at its own — paired over the points, more of them closer there
    // than a fair coin gives (2.5 standard deviations), the mean difference of capped squared
    // distances 2 standard errors above 0, and the previous instant's robust score at most 0.35 of
    // its own.
    const double rate = 1.0 / (1.0 + fit.b);
    bool any = false;
    // First from the camera's own points (every frame), then against the other cameras'.
    for (int j = 0; j < static_cast<int>(cam.frames.size()); ++j) {
      if (!cam.repeated[j] && RepeatsItsPreviousFrame(cam, j)) {
        cam.repeated[j] = true;
        any = true;
      }
    }
    for (const int j : frames) {
      if (cam.repeated[j]) continue;
      const double t = (j - d) / fps + fit.a + fit.b * j / fps;
      double mean = 0.0, se = 0.0;
      long n = 0, better = 0;
      any_view.Compare(j, t, t - 1.0 / (rate * fps), &mean, &se, &n, &better);
      const double z = (better - 0.5 * n) / std::sqrt(0.25 * std::max<long>(n, 1));
      if (n < 6 || !(z > 2.5) || !(mean > 2.0 * se) || !(mean > 0.0)) continue;
      Scorer::Sum own, prev;
      any_view.AddFrame(j, t, &own);
      any_view.AddFrame(j, t - 1.0 / (rate * fps), &prev);
      if (prev.Mean() < 0.35 * own.Mean()) {
        cam.repeated[j] = true;
        any = true;
      }
    }
    if (!any) break;
  }
  out->repeated_frames.clear();
  for (std::size_t j = 0; j < cam.repeated.size(); ++j) {
    if (cam.repeated[j]) out->repeated_frames.push_back(static_cast<int>(j));
  }
  if (windows == 0) {
    out->status = SyncStatus::kInsufficient;
    out->message = "the frames at frame offset " + std::to_string(d) +
                   " share too few points for a sub-frame estimate";
    cam.usable = false;
    return;
  }
  // δ(j) = a + b·j/fps: frame j at j(1 + b)/fps − d/fps + a.
  out->rate_fitted = fit.slope;
  out->rate_ratio = 1.0 / (1.0 + fit.b);
  out->rate_se_ppm = fit.slope ? 1e6 * fit.se_b : 0.0;
  const double t0 = fit.a - d / fps;
  out->frame_offset = static_cast<int>(std::lround(-t0 * fps));
  out->time_offset_s = t0 + out->frame_offset / fps;
  out->time_offset_se_s = fit.se_a;
  out->windows = windows;
  // Final agreement.
  SyncTiming timing{out->frame_offset, out->time_offset_s, out->rate_ratio};
  Scorer::Sum sum;
  for (const int j : OverlapFrames(cams, c, synced, d, fps))
    scorer.AddFrame(j, timing.Time(j, fps), &sum);
  out->points = sum.n;
  out->residual_px = sum.n > 0 ? sum.capped / static_cast<double>(sum.n) : 0.0;
  const double inliers =
      sum.n > 0 ? static_cast<double>(sum.inliers) / static_cast<double>(sum.n) : 0.0;
  if (sum.n < o.min_points || inliers < o.min_inlier_fraction) {
    out->status = SyncStatus::kInsufficient;
    out->message = "at its best timing (frame_offset " + std::to_string(out->frame_offset) +
                   ") only " + std::to_string(sum.n) + " points are seen together, " +
                   MessageNumber(100.0 * inliers) + " % of them within " +
                   MessageNumber(o.inlier_px) +
                   " px: too short an overlap, or an offset beyond the search";
    cam.usable = false;
    return;
  }
  out->message =
      "frame_offset " + std::to_string(out->frame_offset) + ", time_offset " +
      MessageNumber(1e3 * out->time_offset_s) +
      (std::isfinite(out->time_offset_se_s)
           ? " ± " + MessageNumber(1e3 * out->time_offset_se_s) + " ms"
           : std::string(" ms (its uncertainty unknown: one window)")) +
      (fit.slope ? ", rate_ratio 1" + std::string(out->rate_ratio >= 1.0 ? " + " : " − ") +
                       MessageNumber(std::abs(out->rate_ratio - 1.0) * 1e6) + " ppm ± " +
                       MessageNumber(out->rate_se_ppm) + " ppm"
                 : std::string(", rate ratio 1 (no significant rate difference, or windows "
                               "spanning less than ") +
                       MessageNumber(o.min_rate_span_s) + " s)") +
      ", " + std::to_string(out->repeated_frames.size()) + " repeated frame(s), " +
      std::to_string(windows) + " window(s), " + std::to_string(out->points) +
      " points, mean distance " + MessageNumber(out->residual_px) + " px";
}

}  // namespace kt::reconstruct::internal
